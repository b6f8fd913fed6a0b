"""systemd integration: the notify protocol over a real datagram socket, and the unit file."""

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from omr_rt import config as config_mod
from omr_rt.daemon.sdnotify import Notifier

from daemonrig import ROOT, finish, start_daemon, write_config
from simhost import ProcessSim

UNIT = ROOT / "systemd" / "omr-rt.service"


def listen(path):
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.settimeout(0.2)
    return sock


def collect(sock):
    out = []
    while True:
        try:
            out.append(sock.recv(4096).decode())
        except (socket.timeout, BlockingIOError):
            return out


def test_notifier_path_and_abstract_and_absent(tmp_path):
    sock = listen(tmp_path / "notify")
    n = Notifier({"NOTIFY_SOCKET": str(tmp_path / "notify"), "WATCHDOG_USEC": "500000"})
    n.ready("armed")
    n.watchdog()
    n.stopping()
    assert collect(sock) == ["READY=1\nSTATUS=armed", "WATCHDOG=1", "STOPPING=1"]
    assert n.watchdog_interval_s == 0.25
    abstract = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    abstract.bind(f"\0omr-test-{os.getpid()}")
    abstract.settimeout(0.2)
    Notifier({"NOTIFY_SOCKET": f"@omr-test-{os.getpid()}"}).status("hello")
    assert collect(abstract) == ["STATUS=hello"]
    assert not Notifier({}).enabled and Notifier({"WATCHDOG_USEC": "1000", "WATCHDOG_PID": "1"}).watchdog_interval_s == 0
    sock.close(), abstract.close()


def notify_run(tmp_path, channel, *sim_faults, duration=3, extra=""):
    """A daemon under a (fake) systemd: its notify messages with their arrival times [s]."""
    notify = listen(tmp_path / "notify")
    cfg = write_config(tmp_path, extra)
    sim = ProcessSim(channel, cfg, extra=[a for f in sim_faults for a in ("--fault", f)])
    env = dict(os.environ, NOTIFY_SOCKET=str(tmp_path / "notify"), WATCHDOG_USEC="200000")
    daemon = start_daemon(channel, cfg, "--duration", duration, log=tmp_path / "n.mcap", env=env)
    messages = []  # (arrival time, text): read one at a time as they come
    notify.settimeout(0.01)
    while True:
        try:
            messages.append((time.monotonic(), notify.recv(4096).decode()))
        except (socket.timeout, BlockingIOError):
            if daemon.poll() is not None:
                break
    code, summary, err = finish(daemon)
    messages += [(time.monotonic(), m) for m in collect(notify)]
    sim.stop()
    notify.close()
    assert code == 0, err
    return messages, summary


def watchdog_gaps(messages, start="READY=1"):
    """Seconds between consecutive WATCHDOG=1 from the first message starting with ``start`` to
    STOPPING=1 (the first ping counted from that message)."""
    begin = next(t for t, m in messages if m.startswith(start))
    stopping = next(t for t, m in messages if m.startswith("STOPPING=1"))
    pings = [begin] + [t for t, m in messages if m == "WATCHDOG=1" and begin < t < stopping] + [stopping]
    return [b - a for a, b in zip(pings, pings[1:])]


def test_daemon_speaks_the_notify_protocol(tmp_path, channel):
    messages, summary = notify_run(tmp_path, channel)
    texts = [m for _, m in messages]
    ready = [i for i, m in enumerate(texts) if m.startswith("READY=1")]
    assert len(ready) == 1
    assert any(m.startswith("STATUS=ARMING") for m in texts[: ready[0]])
    assert any(m.startswith("STATUS=STOPPING: reference finished") for m in texts[ready[0]:])
    assert texts[-1].startswith("STOPPING=1")
    # WatchdogSec=0.2 s: a ping every 0.1 s; the test collects every 0.2 s at most, and this shared VM
    # stalls for tens of ms, so a gap may read up to 0.2 + 0.06 s
    gaps = watchdog_gaps(messages)
    assert max(gaps) < 0.26 and 0.8 * sum(gaps) / 0.1 <= len(gaps) <= 1.2 * sum(gaps) / 0.1 + 1, gaps


def test_the_watchdog_is_fed_while_waiting_for_fresh_estimates(tmp_path, channel):
    """Encoder estimates lost for the first 2.5 s: the daemon arms, waits for fresh data (READY comes
    once it controls) and keeps pinging systemd's watchdog all along, then runs. (The pre-flight, before
    arming, sees no estimates either: here it only warns, so that the daemon arms.)"""
    messages, summary = notify_run(tmp_path, channel, "drop:for=2.5", duration=2,
                                   extra='[boards]\npreflight = "warn"\n')
    arming = next(t for t, m in messages if m.startswith("STATUS=ARMING"))
    ready = next(t for t, m in messages if m.startswith("READY=1"))
    assert ready - arming > 0.8  # it did wait for the estimates
    gaps = watchdog_gaps(messages, start="STATUS=ARMING")
    assert max(gaps) < 0.26, gaps
    assert summary["exit_reason"] == "stopped: reference finished" and summary["ticks"] > 1500


def unit_settings(text: str) -> dict[str, str]:
    """The [Service] section's settings, as systemd reads them (the last assignment wins)."""
    service = text.split("[Service]", 1)[1].split("\n[", 1)[0]
    pairs = [line.split("=", 1) for line in service.splitlines() if "=" in line and not line.startswith("#")]
    return {key.strip(): value.strip() for key, value in pairs}


def test_a_fault_is_latched_and_a_crash_is_restarted():
    """systemd's rule (systemd.service(5)): Restart=on-failure restarts on a non-zero exit code or
    a signal, except the codes in RestartPreventExitStatus. Exit 3 is the daemon's FAULT, exit 2 a refusal
    (a bad config, or a board the pre-flight refused)."""
    settings = unit_settings(UNIT.read_text())
    assert settings["Restart"] == "on-failure"
    prevented = settings["RestartPreventExitStatus"].split()
    assert prevented == ["2", "3"]
    restarts = lambda code: code != 0 and str(code) not in prevented  # noqa: E731
    assert not restarts(3) and not restarts(2) and restarts(1) and not restarts(0)
    robot = config_mod.load_file(ROOT / "config" / "robot.toml")
    assert robot.daemon.on_start == "hold"  # so that a restart after a crash drives nowhere


def test_unit_file_has_the_required_settings():
    text = UNIT.read_text()
    for line in ("Type=notify", "Restart=on-failure", "WatchdogSec=", "User=omr-rt", "NoNewPrivileges=yes",
                 "ProtectSystem=strict", "ReadWritePaths=/var/log/omr-rt", "AmbientCapabilities=CAP_SYS_NICE",
                 "KillMode=mixed"):
        assert line in text, line
    assert "root" not in text.split("[Service]")[1].split("User=")[1].splitlines()[0]
    config = config_mod.load_file(ROOT / "config" / "robot.toml")
    assert config.logging.folder == "/var/log/omr-rt" and config.can.interface == "socketcan"


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed")
def test_systemd_analyze_verify(tmp_path):
    exe = Path(sys.executable).with_name("omr-rt")
    unit = tmp_path / "omr-rt.service"
    unit.write_text(UNIT.read_text().replace("/opt/omr-rt/.venv/bin/omr-rt", str(exe)))
    result = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True)
    # verify exits 0 on unknown keys and bad values; it only warns, naming the file
    problems = [line for line in result.stderr.splitlines() if "omr-rt.service" in line]
    assert result.returncode == 0 and not problems, result.stderr


LIVE_DROP_IN = ROOT / "systemd" / "omr-rt.service.d" / "live.conf"


def address_families(*texts) -> set[str]:
    """The allowed address families of RestrictAddressFamilies= over a unit and its drop-ins: systemd
    merges the lists of allow-list assignments (systemd.exec(5)); an empty one resets."""
    families: set[str] = set()
    for text in texts:
        for line in text.split("[Service]", 1)[1].splitlines():
            if line.startswith("RestrictAddressFamilies="):
                value = line.split("=", 1)[1].split()
                assert not any(v.startswith("~") for v in value)  # allow-lists only
                families = set(value) if not value else families | set(value)
    return families


def test_ip_only_with_the_live_drop_in():
    """The unit allows no IP socket; the live view's drop-in adds AF_INET and AF_INET6 and nothing else,
    and keeps IP traffic on loopback (IPAddressDeny=any, IPAddressAllow=localhost)."""
    unit, drop_in = UNIT.read_text(), LIVE_DROP_IN.read_text()
    assert address_families(unit) == {"AF_UNIX", "AF_CAN", "AF_NETLINK"}
    assert address_families(unit, drop_in) == {"AF_UNIX", "AF_CAN", "AF_NETLINK", "AF_INET", "AF_INET6"}
    settings = unit_settings(drop_in)
    assert settings["IPAddressDeny"] == "any" and settings["IPAddressAllow"] == "localhost"
    robot = config_mod.load_file(ROOT / "config" / "robot.toml")
    assert not robot.live.enabled  # the unit as shipped matches the config as shipped
    assert "omr-rt.service.d/live.conf" in (ROOT / "README.md").read_text()


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed")
def test_systemd_analyze_verify_with_the_live_drop_in(tmp_path):
    exe = Path(sys.executable).with_name("omr-rt")
    unit = tmp_path / "omr-rt.service"
    unit.write_text(UNIT.read_text().replace("/opt/omr-rt/.venv/bin/omr-rt", str(exe)))
    (tmp_path / "omr-rt.service.d").mkdir()
    (tmp_path / "omr-rt.service.d" / "live.conf").write_text(LIVE_DROP_IN.read_text())
    result = subprocess.run(["systemd-analyze", "verify", str(unit)], capture_output=True, text=True)
    problems = [line for line in result.stderr.splitlines() if "omr-rt" in line or "live.conf" in line]
    assert result.returncode == 0 and not problems, result.stderr
def test_the_can_link_file_sets_the_bitrate_the_robot_config_says():
    """systemd/80-can0.network (systemd.network(5), its [CAN] section) against config/robot.toml."""
    import configparser

    network = configparser.ConfigParser()
    network.optionxform = str
    network.read(ROOT / "systemd" / "80-can0.network")
    robot = config_mod.load_file(ROOT / "config" / "robot.toml")
    assert network["Match"]["Name"] == robot.can.channel == "can0"
    assert int(network["CAN"]["BitRate"]) == robot.can.bitrate == 1_000_000
    assert network["CAN"]["RestartSec"] == "100ms"  # bus-off recovery, as ip link's restart-ms 100
