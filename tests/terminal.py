"""A terminal a test types into and reads, as a person would: a tmux server of the test's own
(after tests/test_teleop.py's), with the scrollback kept."""

from __future__ import annotations

import subprocess
import time
import uuid


class Terminal:
    """One tmux window running ``command`` (a shell line), ``columns`` wide."""

    def __init__(self, command: str, columns: int = 200, rows: int = 50):
        self.server = f"omr-{uuid.uuid4().hex[:8]}"
        self.tmux("new-session", "-d", "-s", "t", "-x", str(columns), "-y", str(rows), command)

    def tmux(self, *args) -> str:
        return subprocess.run(["tmux", "-L", self.server, *args], capture_output=True, text=True, check=True).stdout

    def screen(self) -> str:
        """Everything the window showed, the scrollback too."""
        return self.tmux("capture-pane", "-p", "-S", "-", "-t", "t")

    def wait_for(self, text: str, timeout_s: float = 20.0) -> str:
        deadline = time.monotonic() + timeout_s
        while text not in (screen := self.screen()):
            assert time.monotonic() < deadline, screen
            time.sleep(0.1)
        return screen

    def type(self, text: str) -> None:
        """Keys, then Enter."""
        self.tmux("send-keys", "-t", "t", text, "Enter")

    def close(self) -> None:
        subprocess.run(["tmux", "-L", self.server, "kill-server"], capture_output=True)
