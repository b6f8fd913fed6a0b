import math
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from omr_rt import config as config_mod
from omr_rt.cli.main import main as omr_rt_main

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def paper_config():
    """Section 4.1 of the paper: the built-in defaults."""
    return config_mod.from_dict({}, "<paper>")


def close(a, b, tol=1e-9):
    return all(math.isclose(x, y, rel_tol=tol, abs_tol=tol) for x, y in zip(a, b))


import os
import threading
import uuid


def _children() -> set[int]:
    me = str(os.getpid())
    found = set()
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[1] == me and fields[0] != "Z":
                found.add(int(entry))
    return found


@pytest.fixture(autouse=True)
def no_leaks():
    """Fail a test that leaves a thread or a child process running."""
    threads = set(threading.enumerate())
    children = _children()
    yield
    for _ in range(50):
        extra_threads = [t for t in threading.enumerate() if t not in threads and t.is_alive()]
        extra_children = _children() - children
        if not extra_threads and not extra_children:
            return
        import time

        time.sleep(0.1)
    pytest.fail(f"leaked threads {extra_threads} or child processes {sorted(extra_children)}")


@pytest.fixture(autouse=True)
def private_localcan(tmp_path_factory, monkeypatch):
    """Every test gets its own localcan folder, so tests never share a bus."""
    folder = tmp_path_factory.mktemp("localcan")
    folder.chmod(0o700)
    monkeypatch.setenv("OMR_LOCALCAN_DIR", str(folder))
    return folder


@pytest.fixture
def channel():
    return "t" + uuid.uuid4().hex[:8]


@dataclass
class CliResult:
    """What a run of ``omr-rt`` left: its exit code and its output (the fields of subprocess.run's result)."""

    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def cli(monkeypatch, capsys):
    """``omr-rt ARGS...`` in this process, as cantools' tests call their ``main()``: argv patched,
    stdout and stderr captured, the exit code returned (also from ``sys.exit``, as argparse's
    errors end), the working directory the source tree's. For tests about the command line, not
    about processes, signals or the bus."""
    monkeypatch.chdir(ROOT)

    def run(*args) -> CliResult:
        monkeypatch.setattr(sys, "argv", ["omr-rt", *map(str, args)])
        capsys.readouterr()  # what came before is not this run's
        try:
            code = omr_rt_main()
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        out, err = capsys.readouterr()
        return CliResult(code, out, err)

    return run
