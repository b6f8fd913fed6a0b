import pytest

from omr_rt import config as config_mod
from omr_rt.canbus.budget import frame_bits
from omr_rt.errors import ConfigError


def test_worst_case_frame_bits_match_the_measured_notes():
    assert frame_bits(8) == 135 and frame_bits(4) == 95 and frame_bits(0) == 55


def test_default_budget_counts_the_telemetry():
    budget = config_mod.budget_of(config_mod.from_dict({}))
    # 3 x 135 (encoders) + 3 x 95 (torques) per ms, plus heartbeats at 10 Hz, plus 6 telemetry messages
    # per board at 10 Hz, each asked for by an RTR frame (55 bits) and answered (135 bits)
    telemetry = 3 * 6 * 10 * (55 + 135) / 1000
    assert budget.bits_per_tick == pytest.approx(690 + 3 * 135 / 100 + telemetry)
    assert budget.load == pytest.approx(0.728, abs=1e-3)
    without = config_mod.budget_of(config_mod.from_dict({"boards": {"telemetry_rate_hz": 0}}))
    assert without.load == pytest.approx(0.694, abs=1e-3)
    cyclic = config_mod.budget_of(config_mod.from_dict({"boards": {"telemetry": "cyclic"}}))
    assert cyclic.bits_per_tick == pytest.approx(690 + 3 * 135 / 100 + 3 * 6 * 10 * 135 / 1000)


def test_check_config_warns_above_70_percent(tmp_path, cli):
    path = tmp_path / "eight.toml"
    path.write_text("[can]\ntorque_frame_bytes = 8\n")
    result = cli("check-config", path)
    assert result.returncode == 0
    assert "warning: CAN bus load 84.8%" in result.stdout


def test_over_100_percent_is_refused_everywhere(tmp_path, cli):
    text = "[can]\nbitrate = 500000\n"
    with pytest.raises(ConfigError, match="the bus cannot carry this: CAN bus load 145.6%"):
        config_mod.load_string(text, "slow.toml")
    path = tmp_path / "slow.toml"
    path.write_text(text)
    result = cli("check-config", path)
    assert result.returncode == 2 and "cannot carry" in result.stderr and result.stdout == ""


def test_check_config_ok_on_shipped_files(cli):
    for name in ("config/omr.toml", "config/robot.toml", "config/bringup.toml"):
        result = cli("check-config", name)
        assert result.returncode == 0, result.stderr
        assert "condition (14) holds" in result.stdout and result.stdout.strip().endswith(": ok")
