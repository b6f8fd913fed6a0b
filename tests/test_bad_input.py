"""Bad input: random frames at the daemon's frame handling, and every config field given wrong."""

import dataclasses
import math
import typing

import can
import pytest
from hypothesis import given, settings, strategies as st

from omr_rt.canbus import cansimple as cs
from omr_rt import config as config_mod
from omr_rt.config.schema import SECTIONS
from omr_rt.errors import ConfigError
from omr_rt.daemon.hardware import OdriveAxes

from daemonrig import finish, start_daemon, write_config


class NoBus:
    def send(self, msg):
        raise AssertionError("handling a frame must not send")


frames = st.builds(
    lambda ident, data, rtr, err, ext: can.Message(arbitration_id=ident & (0x1FFFFFFF if ext else 0x7FF),
                                                   data=b"" if rtr else data, dlc=8 if rtr else len(data),
                                                   is_remote_frame=rtr, is_error_frame=err, is_extended_id=ext),
    st.integers(0, 0x1FFFFFFF), st.binary(max_size=8), st.booleans(), st.booleans(), st.booleans())


@settings(max_examples=400)
@given(st.lists(frames, max_size=40), st.lists(st.floats(0.0, 0.01), min_size=40, max_size=40))
def test_random_frames_never_raise_and_are_counted(batch, gaps):
    hw = OdriveAxes(NoBus(), config_mod.CanConfig(), max_wheel_speed_rad_s=200.0)
    now = 0.0
    for msg, gap in zip(batch, gaps):
        now += gap
        hw.handle(msg, now)
    assert hw.rx == len(batch)
    for axis in hw.axes.values():
        assert math.isfinite(axis.wheel_angle_rad) and math.isfinite(axis.wheel_speed_rad_s)
        assert abs(axis.wheel_speed_rad_s) <= 200.0
    # every frame is accounted for: used, or counted as foreign, invalid or inconsistent
    used = sum(a.encoder_count for a in hw.axes.values())
    assert used + hw.foreign + hw.invalid + hw.inconsistent <= hw.rx


@settings(max_examples=200)
@given(st.integers(0, 2), st.floats(allow_nan=True, allow_infinity=True, width=32),
       st.floats(allow_nan=True, allow_infinity=True, width=32))
def test_encoder_values_of_any_kind(node, pos, vel):
    hw = OdriveAxes(NoBus(), config_mod.CanConfig(), max_wheel_speed_rad_s=200.0)
    frame_id, data = cs.encode(node, cs.EncoderEstimates(pos, vel))
    hw.handle(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False), 1.0)
    axis = hw.axes[node]
    if math.isfinite(pos) and math.isfinite(vel) and abs(vel) * 2 * math.pi <= 200.0:
        assert axis.encoder_count == 1 and hw.invalid == 0
    else:
        assert axis.encoder_count == 0 and hw.invalid == 1


def _fields():
    """(section, key, a value of the wrong type) for every field of every section."""
    out = []
    for section in SECTIONS:
        cls = typing.get_type_hints(config_mod.Config)[section]
        for f in dataclasses.fields(cls):
            hint = typing.get_type_hints(cls)[f.name]
            if dataclasses.is_dataclass(hint):
                continue  # a sub-table: its own fields come from the trajectory tables below
            key = "lambda" if f.name == "lambda_" else f.name
            wrong = {str: 3, bool: "yes", int: "many", float: "fast"}.get(hint, "wrong")
            out.append((section, key, wrong))
    return out


@pytest.mark.parametrize("section, key, wrong", _fields(), ids=lambda v: str(v))
def test_every_field_with_a_wrong_type_is_one_line(section, key, wrong):
    value = f'"{wrong}"' if isinstance(wrong, str) else wrong
    with pytest.raises(ConfigError) as err:
        config_mod.load_string(f"[{section}]\n{key} = {value}\n", "bad.toml")
    text = str(err.value)
    assert text.startswith("bad.toml: ") and key in text and "\n" not in text


@pytest.mark.parametrize("text, message", [
    ("[daemon]\nmax_encoder_loss = 1.5\n", "max_encoder_loss is a fraction"),
    ("[daemon]\nsched_fifo_priority = 120\n", "sched_fifo_priority must be 0"),
    ("[daemon]\nspin_s = 0.5\n", "spin_s must be"),
    ("[can]\nnode_ids = [0, 0, 1]\n", "three different ids"),
    ("[can]\nnode_ids = [0, 1, 70]\n", "three different ids"),
    ("[firmware_sim]\nplant_step_s = 0.01\n", "plant_step_s must not exceed"),
    ("[logging]\nrotate_bytes = -1\n", "rotate_bytes"),
    ("[logging]\nencoding = \"protobuf\"\n", r"\[logging\] encoding must be one of cdr, json"),
    ("[logging]\nkeep_bytes = -1\n", "keep_bytes and keep_days must be >= 0"),
    ("[logging]\nkeep_days = -0.5\n", "keep_bytes and keep_days must be >= 0"),
    ("[trajectory.daisy]\nperiod_s = 0.0\n", "period_s must be > 0"),
])
def test_out_of_range_values(text, message):
    with pytest.raises(ConfigError, match=message):
        config_mod.load_string(text, "bad.toml")


def test_bad_config_sends_nothing(tmp_path, channel):
    cfg = write_config(tmp_path, "[can]\nbitrate = \"fast\"\n", base=False, tolerant=False)
    with can.Bus(interface="localcan", channel=channel) as sniffer:
        code, summary, err = finish(start_daemon(channel, cfg, "--duration", 1))
        assert code == 2 and summary is None and err.count("\n") == 1 and "bitrate" in err
        assert sniffer.recv(0.3) is None
