"""Check a vcan run: the daemon's MCAP log against candump, and the run's results.

    python scripts/vcan_check.py OUT_DIR

candump saw every frame on vcan0. Frames the host sends (commands and RTR
requests) must equal the log's /can/tx, in order; frames the boards send must
equal the log's /can/rx, in order, with the same kernel timestamps. In lockstep
each side waits for the other, so per direction the log's order is the bus
order. At the end candump holds board frames that the daemon, already stopping,
never read: the answer to its last tick (estimates, heartbeats), the step its
zero-torque stop triggers, and the heartbeats after IDLE. Each must come after
the daemon's last control step on the bus.
The last line says what failed, or "vcan-test: ok ...".
"""

import json
import sys
from pathlib import Path

from omr_rt.canbus import cansimple as cs
from omr_rt.logs.reader import McapLog

HOST_COMMANDS = {cs.Estop.CMD, cs.SetAxisState.CMD, cs.SetControllerMode.CMD, cs.SetInputTorque.CMD,
                 cs.Reboot.CMD, cs.ClearErrors.CMD}
TRAILING_ALLOWED = 12  # 2 x (3 estimates + 3 heartbeats)


def fail(reason: str) -> int:
    print(f"vcan-test: FAILED: {reason}")
    return 1


def candump_frames(path: Path):
    """[(timestamp, id, rtr, data)] from `candump -L` lines: (ts) vcan0 ID#DATA or ID#R."""
    frames = []
    for line in path.read_text().splitlines():
        parts = line.split()
        if len(parts) != 3:
            continue
        stamp = float(parts[0].strip("()"))
        ident, _, payload = parts[2].partition("#")
        rtr = payload.startswith("R")
        frames.append((stamp, int(ident, 16), rtr, b"" if rtr else bytes.fromhex(payload)))
    return frames


def main(out: Path) -> int:
    for name in ("run.json", "run.mcap", "candump.log", "daemon.exit"):
        if not (out / name).exists():
            return fail(f"{name} is missing (see {out}/run.err and sim.err)")
    exit_code = int((out / "daemon.exit").read_text().strip() or -1)
    if exit_code != 0:
        return fail(f"daemon exited with {exit_code}: {(out / 'run.err').read_text().strip()[-300:]}")
    summary = json.loads((out / "run.json").read_text())
    log = McapLog(out / "run.mcap")
    logged = {"rx": [], "tx": []}
    for topic, _, f in log.messages(topics=["/can/rx", "/can/tx"]):
        logged[topic[-2:]].append((f["timestamp"], f["id"], f["is_rtr"], bytes(f["data"])))
    if not log.finished:
        return fail(f"the MCAP log was not finished: {log.status()}")
    drops = [line for line in (out / "candump.log").read_text().splitlines() if line.startswith("DROPCOUNT")]
    if drops:
        return fail(f"candump itself lost frames, so it cannot vouch for the log: {drops[-1]}")
    dumped = candump_frames(out / "candump.log")
    host = [f for f in dumped if f[2] or (f[1] & 0x1F) in HOST_COMMANDS]
    boards = [f for f in dumped if not (f[2] or (f[1] & 0x1F) in HOST_COMMANDS)]
    strip = lambda frames: [(i, r, d) for _, i, r, d in frames]  # noqa: E731
    if strip(host) != strip(logged["tx"]):
        return fail(f"sent frames differ: candump {len(host)}, log {len(logged['tx'])}")
    n = len(logged["rx"])
    if strip(boards[:n]) != strip(logged["rx"]):
        first = next(k for k, (a, b) in enumerate(zip(strip(boards), strip(logged["rx"]))) if a != b)
        return fail(f"received frames differ from candump at frame {first} of {n}")
    trailing = boards[n:]
    torques = [f for f in host if not f[2] and (f[1] & 0x1F) == cs.SetInputTorque.CMD]
    last_step = torques[-6][0]  # the last tick's three commands (the stop's three zeros follow)
    if len(trailing) > TRAILING_ALLOWED or any(f[0] < last_step for f in trailing):
        return fail(f"{len(trailing)} board frames never reached the daemon's log, "
                    f"{sum(f[0] < last_step for f in trailing)} of them before its last control step")
    skew = max(abs(a[0] - b[0]) for a, b in zip(boards, logged["rx"]))
    if skew > 2e-6:
        return fail(f"receive timestamps differ from the kernel's by up to {skew * 1e6:.1f} us")
    stop = summary.get("stop") or {}
    if summary["ticks"] <= 3000 or summary["frames"]["torque_commands"] != 3 * summary["ticks"] \
            or stop.get("kind") != "controlled":
        return fail(f"ticks {summary['ticks']}, torque commands {summary['frames']['torque_commands']}, "
                    f"stop {stop}")
    if max(summary["max_bound_violation"]) > 0.03 * 0.3:
        return fail(f"bounds not kept: violation {summary['max_bound_violation']}")
    if summary["time_to_converge_s"] is None or summary["time_to_converge_s"] > 3.0:
        return fail(f"did not converge: {summary['time_to_converge_s']}")
    print(f"vcan-test: ok: {len(dumped)} frames on vcan0, tx {len(host)} and rx {n} identical to candump "
          f"(kernel timestamps within {skew * 1e6:.1f} us), {summary['ticks']} ticks, "
          f"max violation {max(summary['max_bound_violation']):.4f}, converged after "
          f"{summary['time_to_converge_s']:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
