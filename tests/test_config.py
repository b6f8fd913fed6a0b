import pytest

from omr_rt import config as config_mod
from omr_rt.errors import ConfigError


def load(text):
    return config_mod.load_string(text, "test.toml")


def test_default_file_is_the_paper_and_valid():
    cfg = config_mod.load(None)
    assert cfg.controller.lower_bounds == (-0.2, -0.2, -0.35)
    assert cfg.controller.lambda_ == (1.0, 1.0, 1.0)
    assert cfg.trajectory.daisy.m == 5


@pytest.mark.parametrize(
    "text, message",
    [
        ("[robot]\nmass = 3\n", "unknown key 'mass'"),
        ("[nonsense]\n", "unknown section [nonsense]"),
        ("[controller]\ndelta = [0.0, 0.01, 0.01]\n", "delta: must be > 0"),
        ("[controller]\nlambda = [1, -1, 1]\n", "lambda: must be > 0"),
        ("[controller]\nkp = [1, 1, 0]\nkd = [1, 1, 1]\n", "kp: must be > 0"),
        ("[controller]\nkp = [1, 1, 1]\n", "give both kp and kd"),
        ("[controller]\ndelta = [0.3, 0.01, 0.01]\n", "lower + delta"),
        ("[controller]\nlower_bounds = [0.1, -0.2, -0.35]\n", "need lower < 0 < upper"),
        ("[controller]\nupper_bounds = [0.25, 0.25]\n", "expected a list of 3 numbers"),
        ("[robot]\nmass_kg = \"heavy\"\n", "expected a number"),
        ("[robot]\nmass_kg = -1.0\n", "mass_kg must be > 0"),
        ("[robot]\nwheel_angles_deg = [0, 90, 180]\n", "120 deg apart"),
        ("[trajectory]\nname = \"spiral\"\n", "name must be one of"),
        ("[simulation]\nintegrator = \"leapfrog\"\n", "integrator must be"),
        ("[robot\n", "not valid TOML"),
    ],
)
def test_bad_configs_are_refused_with_one_line(text, message):
    with pytest.raises(ConfigError) as err:
        load(text)
    assert message in str(err.value)
    assert "\n" not in str(err.value)
    assert str(err.value).startswith("test.toml")


def test_lambda_key_and_gain_alternatives():
    cfg = load("[controller]\nkp = [9, 9, 16]\nkd = [6, 6, 8]\nlambda = [0.1, 0.1, 0.1]\n")
    assert cfg.controller.gains == ((9.0, 9.0, 16.0), (6.0, 6.0, 8.0))
    assert cfg.controller.lambda_ == (0.1, 0.1, 0.1)


def test_plant_overrides_only_what_is_set():
    cfg = load("[plant]\nmass_kg = 14.0\n")
    assert cfg.plant_robot().mass_kg == 14.0
    assert cfg.plant_robot().wheel_radius_m == cfg.robot.wheel_radius_m


def test_cli_refuses_bad_config_with_one_line_and_exit_2(tmp_path, cli):
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller]\ndelta = [0.0, 0.01, 0.01]\n")
    result = cli("check-config", str(bad))
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "omr-rt: error:" in result.stderr
    assert "Traceback" not in result.stderr


def test_cli_refuses_condition_14_violation(tmp_path, cli):
    tight = tmp_path / "tight.toml"
    tight.write_text("[controller]\nupper_bounds = [0.19, 0.25, 0.3]\n")
    result = cli("simulate", "--config", str(tight), "--json")
    assert result.returncode == 2
    assert "condition (14) on x" in result.stderr and result.stdout == ""


def test_cli_missing_file_and_bad_number(cli):
    assert "cannot read config" in cli("check-config", "/nonexistent.toml").stderr
    result = cli("simulate", "--duration", "abc")
    assert result.returncode == 2 and "not a number" in result.stderr
