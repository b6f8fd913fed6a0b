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


def test_friction_is_per_wheel_zero_in_robot_and_overridden_by_plant():
    cfg = load("[plant]\nmass_kg = 13.0\nviscous_friction_nm_s_per_rad = [0.004, 0.005, 0.006]\n")
    assert cfg.robot.viscous_friction_nm_s_per_rad == (0.0, 0.0, 0.0)  # the paper's model
    assert cfg.plant_robot().viscous_friction_nm_s_per_rad == (0.004, 0.005, 0.006)
    assert cfg.plant_robot().coulomb_friction_nm == (0.0, 0.0, 0.0)  # not overridden: [robot]'s
    cfg = load("[robot]\ncoulomb_friction_nm = [0.01, 0, 0.02]\n")
    assert cfg.plant_robot().coulomb_friction_nm == (0.01, 0.0, 0.02)
    assert cfg.warnings == ()


def test_moved_viscous_friction_is_read_per_wheel_with_a_warning():
    cfg = load("[firmware_sim]\nviscous_friction_nm_s_per_rad = 0.002\n")
    assert cfg.plant_robot().viscous_friction_nm_s_per_rad == (0.002, 0.002, 0.002)
    (warning,) = cfg.warnings
    assert "[firmware_sim] viscous_friction_nm_s_per_rad is now [plant] viscous_friction_nm_s_per_rad" in warning
    assert "[0.002, 0.002, 0.002]" in warning


@pytest.mark.parametrize("text, message", [
    ("[firmware_sim]\nviscous_friction_nm_s_per_rad = 0.1\n[plant]\nviscous_friction_nm_s_per_rad = [0.1, 0.1, 0.1]\n",
     "give it once, in [plant]"),
    ("[firmware_sim]\nviscous_friction_nm_s_per_rad = true\n", "expected a list of 3 numbers"),
    ("[plant]\ncoulomb_friction_nm = [0.1, -0.1, 0.1]\n",
     "[plant] coulomb_friction_nm: must be >= 0 on every wheel, got -0.1 on wheel 2"),
    ("[robot]\nviscous_friction_nm_s_per_rad = [-1, 0, 0]\n", "[robot] viscous_friction_nm_s_per_rad: must be >= 0"),
    ("[plant]\nviscous_friction_nm_s_per_rad = 0.1\n", "expected a list of 3 numbers"),
])
def test_bad_friction_is_refused_with_one_line(text, message):
    with pytest.raises(ConfigError) as err:
        load(text)
    assert message in str(err.value) and "\n" not in str(err.value)
