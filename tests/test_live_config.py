"""[live] and --live: refusals in one line, the address, the warning for a host other than loopback."""

import pytest

from omr_rt import config as config_mod
from omr_rt.errors import ConfigError
from omr_rt.live.address import is_loopback, parse_address, read_tls, warning


@pytest.mark.parametrize("text, message", [
    ("[live]\nport = 0\n", "[live] port must be in 1..65535, got 0"),
    ("[live]\nport = 70000\n", "[live] port must be in 1..65535"),
    ("[live]\nrate_hz = 0.0\n", "[live] rate_hz must be in (0, 1000]"),
    ("[live]\ntls_cert = \"a.pem\"\n", "[live] give both tls_cert and tls_key"),
    ("[live]\nenabled = true\n[logging]\nenabled = false\n", "[live] enabled needs [logging] enabled = true"),
    ("[live]\nenabled = true\naccept_commands = true\n[commands]\nenabled = false\n",
     "[live] accept_commands needs [commands] enabled = true"),
    ("[live]\nhost = \"\"\n", "[live] host must not be empty"),
    ("[live]\nweb = 1\n", "[live] unknown key 'web'"),
])
def test_bad_live_sections_are_refused_with_one_line(text, message):
    with pytest.raises(ConfigError) as err:
        config_mod.load_string(text, "test.toml")
    assert message in str(err.value) and "\n" not in str(err.value)


def test_addresses():
    assert parse_address("") == ("127.0.0.1", 8765)
    assert parse_address("9000") == ("127.0.0.1", 9000)
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_address("[::1]:9000") == ("::1", 9000)
    for bad, message in (("web", "the port must be a number"), (":9", "no host before the colon"),
                         ("1:99999", "the port must be in 1..65535")):
        with pytest.raises(ConfigError, match=message):
            parse_address(bad)
    assert is_loopback("127.0.0.1") and is_loopback("127.3.4.5") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5") and not is_loopback("robot.local")
    assert warning("127.0.0.1", 8765, False) is None
    line = warning("0.0.0.0", 8765, False)
    assert "no authentication" in line and "tls_cert" in line and "ssh -L 8765:127.0.0.1:8765" in line
    assert "TLS is on" in warning("0.0.0.0", 8765, True)


def test_tls_files(tmp_path):
    assert read_tls("", "") == (None, None)
    (tmp_path / "c.pem").write_bytes(b"CERT")
    (tmp_path / "k.pem").write_bytes(b"KEY")
    assert read_tls(str(tmp_path / "c.pem"), str(tmp_path / "k.pem")) == (b"CERT", b"KEY")
    with pytest.raises(ConfigError, match=r"\[live\] tls_key: cannot read .*nope.pem: No such file"):
        read_tls(str(tmp_path / "c.pem"), str(tmp_path / "nope.pem"))


@pytest.mark.parametrize("args, message", [
    (["run", "--live", "web"], "--live web: the port must be a number, got 'web'"),
    (["replay", "missing.mcap", "--live", "1:0"], "--live 1:0: the port must be in 1..65535"),
    (["replay", "missing.mcap", "--live", "--to-bus"], "--to-bus and --live: give one"),
])
def test_bad_live_arguments_are_one_line_and_exit_2(cli, args, message):
    result = cli(*args)
    assert result.returncode == 2 and result.stderr.strip() == f"omr-rt: error: {message}"


def test_replay_live_of_a_file_that_is_not_a_log_is_one_line(cli, tmp_path):
    (tmp_path / "x.mcap").write_bytes(b"not mcap")
    result = cli("replay", str(tmp_path / "x.mcap"), "--live", "18999")
    assert result.returncode != 0 and result.stderr.strip().startswith("omr-rt: error: ")
    assert "Traceback" not in result.stderr


def test_a_host_other_than_loopback_gets_one_warning_line(tmp_path):
    """192.0.2.1 (TEST-NET-1) is no address of this machine: nothing listens anywhere but the line is
    said, and the server that cannot bind says so; the daemon fails on the bogus bus as it would."""
    import subprocess
    import sys

    from daemonrig import ROOT, write_config

    config = write_config(tmp_path, f'[logging]\nfolder = "{tmp_path}"\n')
    result = subprocess.run([sys.executable, "-m", "omr_rt.cli.main", "run", "--config", str(config), "--live",
                             "192.0.2.1:18978", "--interface", "bogus", "--channel", "x"], cwd=ROOT,
                            capture_output=True, text=True, timeout=60)
    warnings = [line for line in result.stderr.splitlines() if line.startswith("omr-rt: warning: [live]")]
    assert len(warnings) == 1 and "no authentication" in warnings[0], result.stderr
    assert "omr-rt: live: cannot serve on 192.0.2.1:18978" in result.stderr
    assert result.returncode == 1 and "cannot open CAN bus bogus:x" in result.stdout


def test_the_daemons_process_never_loads_foxglove_sdk():
    """The SDK's threads must not exist beside the loop: the daemon's modules import it nowhere (only the
    forked live server and replay --live do)."""
    import subprocess
    import sys

    from daemonrig import ROOT

    code = ("import sys; from omr_rt.cli.main import build_parser; build_parser(); import omr_rt.daemon.service; "
            "import omr_rt.live.process, omr_rt.live.address; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'foxglove'))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
