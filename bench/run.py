"""``make bench``: speed figures, median of repeated runs, each beside its baseline.

Run a subset with ``python bench/run.py controller simulator``. Each section
returns rows (figure, value, baseline, baseline name, target).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from omr_rt import config as config_mod
from omr_rt.control import numpy_oracle as reference  # noqa: E402
from omr_rt.control.controllers import make_controller  # noqa: E402
from omr_rt.control.model import RobotModel  # noqa: E402
from omr_rt.analysis.simulator import setup_from, simulate  # noqa: E402
from omr_rt.control.trajectories import make_trajectory  # noqa: E402

SECTIONS: dict = {}


def section(fn):
    SECTIONS[fn.__name__] = fn
    return fn


def median_of(fn, repeats: int) -> float:
    return statistics.median(fn() for _ in range(repeats))


@section
def controller():
    cfg = config_mod.from_dict({})
    bv = make_controller("bv", RobotModel.from_config(cfg.robot), cfg.controller)
    traj = make_trajectory(cfg.trajectory)
    refs = [traj.sample(k * 1e-3) for k in range(2000)]
    states = [((0.1 * np.sin(k), 0.2, 0.3), (0.24, -0.19, 0.29)) for k in range(2000)]
    c = cfg.controller
    kp, kd = c.gains

    def ours():
        start = time.perf_counter()
        for (q, v), r in zip(states, refs):
            bv.update(q, v, r)
        return (time.perf_counter() - start) / len(refs) * 1e6

    def numpy_matrix():
        start = time.perf_counter()
        for (q, v), r in zip(states, refs):
            reference.bounded_velocity(cfg.robot, kp, kd, c.lower_bounds, c.upper_bounds, c.delta,
                                       c.lambda_, q, v, r.q, r.qdot, r.qddot)
        return (time.perf_counter() - start) / len(refs) * 1e6

    return [("BV controller update [us]", median_of(ours, 9), median_of(numpy_matrix, 5),
             "numpy matrices + np.linalg.inv", "<= 10")]


@section
def simulator():
    cfg = config_mod.from_dict({})
    setup = setup_from(cfg, controller="bv")

    def ours():
        start = time.perf_counter()
        simulate(cfg, setup)
        return time.perf_counter() - start

    def numpy_loop():
        traj = make_trajectory(cfg.trajectory)
        c, robot = cfg.controller, cfg.robot
        kp, kd = c.gains
        M_inv = np.linalg.inv(reference.inertia_matrix(robot))
        q, v = np.zeros(3), np.zeros(3)
        start = time.perf_counter()
        out = []
        for k in range(25001):
            r = traj.sample(k * 1e-3)
            tau, _, _ = reference.bounded_velocity(robot, kp, kd, c.lower_bounds, c.upper_bounds,
                                                   c.delta, c.lambda_, q, v, r.q, r.qdot, r.qddot)
            out.append(tau)
            acc = M_inv @ (reference.input_matrix(robot, q[2]) @ tau - reference.coriolis_matrix(robot, v) @ v)
            q, v = q + 1e-3 * v, v + 1e-3 * acc
        return time.perf_counter() - start

    return [("25 s daisy, BV, 1 ms Euler [s]", median_of(ours, 5), median_of(numpy_loop, 3),
             "same loop with numpy matrices", "<= 0.5")]


ROOT = Path(__file__).resolve().parent.parent
PEER = str(ROOT / "bench" / "can_peer.py")


def _private_localcan():
    import os
    import tempfile

    os.environ["OMR_LOCALCAN_DIR"] = tempfile.mkdtemp(prefix="omr-bench-")


def _peer(*args):
    import subprocess

    proc = subprocess.Popen([sys.executable, PEER, *map(str, args)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc


def _round_trips(bus, count: int) -> float:
    import can

    samples = []
    for k in range(count):
        start = time.perf_counter()
        bus.send(can.Message(arbitration_id=0x100, data=k.to_bytes(4, "little"), is_extended_id=False))
        reply = bus.recv(2.0)
        samples.append(time.perf_counter() - start)
        assert reply is not None and reply.arbitration_id == 0x101
    return statistics.median(samples) * 1e6


@section
def localcan():
    import threading

    import can

    _private_localcan()

    def localcan_rtt(busy_us):
        echo = _peer("rtt", "echo", busy_us)
        with can.Bus(interface="localcan", channel="rtt", busy_poll_us=busy_us) as bus:
            value = median_of(lambda: _round_trips(bus, 1000), 5)
            bus.send(can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False))
        echo.wait(10)
        return value

    def unix_floor():
        """Bare Unix datagram echo between two processes: the kernel's wake-up floor."""
        import os
        import socket
        import tempfile

        folder = tempfile.mkdtemp()
        a, b = (socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) for _ in range(2))
        a.bind(f"{folder}/a"), b.bind(f"{folder}/b")
        pid = os.fork()
        if pid == 0:
            while (data := b.recv(64)) != b"q":
                b.sendto(data, f"{folder}/a")
            os._exit(0)
        samples = []
        for _ in range(3000):
            start = time.perf_counter()
            a.sendto(b"x" * 26, f"{folder}/b")
            a.recv(64)
            samples.append(time.perf_counter() - start)
        a.sendto(b"q", f"{folder}/b")
        os.waitpid(pid, 0)
        a.close(), b.close()
        return statistics.median(samples) * 1e6

    ours = localcan_rtt(0.0)
    busy = localcan_rtt(200.0)

    def virtual_rtt():
        a = can.Bus(interface="virtual", channel="bench-rtt")
        b = can.Bus(interface="virtual", channel="bench-rtt")

        def serve():
            while (msg := b.recv(2.0)) is not None and msg.arbitration_id != 0x7FF:
                b.send(can.Message(arbitration_id=msg.arbitration_id + 1, data=msg.data, is_extended_id=False))

        thread = threading.Thread(target=serve)
        thread.start()
        value = _round_trips(a, 1000)
        a.send(can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False))
        thread.join()
        a.shutdown(), b.shutdown()
        return value

    baseline = median_of(virtual_rtt, 5)
    floor = median_of(unix_floor, 3)
    return [("localcan round trip, 2 processes [us]", ours, baseline,
             "python-can virtual, 2 threads", ">= 5x lower"),
            ("  same, busy_poll_us=200 [us]", busy, baseline, "python-can virtual, 2 threads", ">= 5x lower"),
            ("  bare Unix datagram echo, 2 processes [us]", floor, baseline, "python-can virtual, 2 threads",
             "(the floor)")]


@section
def localcan_load():
    import json

    import numpy as np

    _private_localcan()
    rate, seconds = 10_000 / 3, 10.0
    peers = [_peer("load", "stream", rate, seconds, ident) for ident in (0x10, 0x20, 0x30)]
    for p in peers:
        p.stdin.write("\n")
        p.stdin.flush()
    results = [json.loads(p.communicate(timeout=60)[0].strip().splitlines()[-1]) for p in peers]
    sent = sum(r["sent"] for r in results)
    expected = sum(sent - r["sent"] for r in results)  # everyone receives everyone else's
    received = sum(sum(r["received"].values()) for r in results)
    latencies = np.concatenate([r["latencies_us"] for r in results])
    return [
        ("3 processes, 10k frames/s, 10 s: frames lost", expected - received, None, "-", "0"),
        ("  one-way latency p50 [us]", float(np.percentile(latencies, 50)), None, "-", "-"),
        ("  one-way latency p99 [us]", float(np.percentile(latencies, 99)), None, "-", "-"),
    ]


@section
def firmware_sim_cpu():
    import resource
    import subprocess

    import can

    from omr_rt.canbus import cansimple as cs

    _private_localcan()
    seconds = 5.0

    def run(with_host: bool) -> float:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        proc = subprocess.Popen([sys.executable, "-m", "firmware_sim", "--interface", "localcan",
                                 "--channel", "cpu"], cwd=ROOT, stdout=subprocess.DEVNULL)
        with can.Bus(interface="localcan", channel="cpu") as host:
            time.sleep(1.0)  # start-up (counted: the figure is an upper bound)
            start = time.monotonic()
            k = 0
            while time.monotonic() - start < seconds:
                if with_host:
                    for node in (0, 1, 2):
                        frame_id, data = cs.encode(node, cs.SetInputTorque(0.0))
                        host.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
                k += 1
                while host.recv(0) is not None:
                    pass
                time.sleep(max(0.0, start + k * 0.001 - time.monotonic()))
            proc.send_signal(15)
            proc.wait(10)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        return 100.0 * cpu / (seconds + 1.0)  # includes start-up: an upper bound

    return [("firmware-sim CPU at 1 kHz, host sending torques [% of a core]", run(True), run(False),
             "same, no host traffic", "-")]


def _daemon_run(seconds: float, logging: bool, channel: str, burners: int = 0) -> dict:
    """The daemon for ``seconds`` at 1 kHz against firmware-sim in real time, both as processes.

    SCHED_FIFO 80, the loop pinned to CPU 1, mlockall and sleep-then-spin (as config/robot.toml), where the
    system allows it
    (the run's "warnings" say what it did not); the simulator on CPU 0.
    """
    import json
    import os
    import subprocess
    import tempfile

    folder = tempfile.mkdtemp(prefix="omr-bench-daemon-")
    cfg = Path(folder) / "bench.toml"
    cfg.write_text((ROOT / "config" / "omr.toml").read_text() + f"""
[daemon]
sched_fifo_priority = 80
cpu_affinity = [1]
lock_memory = true
spin_s = 0.0003
# a measurement, not a safety test: this shared VM stalls 50-100 ms now and then, which would
# (rightly) FAULT the run at the default limits; the stalls show as misses and lateness max
max_encoder_age_s = 0.5
heartbeat_timeout_s = 1.0

[firmware_sim]
watchdog_timeout_s = 0.5

[logging]
enabled = {"true" if logging else "false"}
folder = "{folder}"
""")
    pin = (lambda: os.sched_setaffinity(0, {0})) if (os.cpu_count() or 1) > 1 else None
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(burners)]
    sim = subprocess.Popen([sys.executable, "-m", "firmware_sim", "--config", str(cfg), "--interface", "localcan",
                            "--channel", channel, "--json"], cwd=ROOT, stdout=subprocess.PIPE,
                           preexec_fn=pin)
    daemon = subprocess.run([sys.executable, "-m", "omr_rt.cli.main", "run", "--config", str(cfg),
                             "--interface", "localcan", "--channel", channel, "--duration", str(seconds),
                             "--json"], cwd=ROOT, capture_output=True, text=True)
    sim.terminate()
    sim.communicate(timeout=30)
    for proc in busy:
        proc.kill()
        proc.wait()
    if daemon.returncode != 0:
        raise SystemExit(f"bench: daemon failed: {daemon.stderr.strip() or daemon.stdout[-400:]}")
    return json.loads(daemon.stdout)


@section
def daemon():
    _private_localcan()
    seconds = 60.0
    on = _daemon_run(seconds, True, "bench-on")
    off = _daemon_run(seconds, False, "bench-off")
    ticks = on["ticks"] + on["skipped_ticks"]
    frames = on["frames"]
    lost = frames["dropped"] + on["log_dropped_batches"]
    rows = [
        (f"daemon 1 kHz {seconds:g} s, logging on: deadline misses [%]", 100.0 * on["deadline_misses"] / ticks,
         100.0 * off["deadline_misses"] / (off["ticks"] + off["skipped_ticks"]), "same, logging off", "<= 0.1"),
        ("  wake-up lateness p99 [us]", on["wake_latency_us"]["p99"], off["wake_latency_us"]["p99"],
         "same, logging off", "<= 100; on - off <= 20"),
        ("  wake-up lateness max [us]", on["wake_latency_us"]["max"], off["wake_latency_us"]["max"],
         "same, logging off", "-"),
        ("  compute p50 [us]", on["compute_us"]["p50"], off["compute_us"]["p50"], "same, logging off", "-"),
        ("  compute p99 [us]", on["compute_us"]["p99"], off["compute_us"]["p99"], "same, logging off", "<= 100"),
        ("  skipped ticks (overruns)", on["skipped_ticks"], off["skipped_ticks"], "same, logging off", "-"),
        ("  frames lost (bus drops + log batches)", lost, off["frames"]["dropped"], "same, logging off", "0"),
    ]
    if on["warnings"]:
        rows.append(("  real-time set-up warnings", len(on["warnings"]), None, "; ".join(on["warnings"]), "-"))
    return rows


# peak memory from VmHWM, the process's own high-water mark: ru_maxrss after exec keeps the
# parent's (Linux carries it over exec), which here is the bench process's
_PEAK_KIB = "int(next(l for l in open('/proc/self/status') if l.startswith('VmHWM')).split()[1])"
_READ_OURS = """
import sys, time
from omr_rt.analysis.replay import report
start = time.perf_counter()
summary = report(sys.argv[1])
elapsed = time.perf_counter() - start
print(summary["recovered_messages"], elapsed, PEAK)
""".replace("PEAK", _PEAK_KIB)
_READ_BASELINE = """
import json, sys, time
from mcap.reader import make_reader
start = time.perf_counter()
n = 0
with open(sys.argv[1], "rb") as fh:
    for schema, channel, message in make_reader(fh).iter_messages():
        json.loads(message.data)
        n += 1
elapsed = time.perf_counter() - start
print(n, elapsed, PEAK)
""".replace("PEAK", _PEAK_KIB)


@section
def replay():
    """Replay report of a synthetic 1 kHz log (an hour by default; OMR_BENCH_REPLAY_S to change)."""
    import os
    import subprocess
    import tempfile

    seconds = float(os.environ.get("OMR_BENCH_REPLAY_S", "3600"))
    path = Path(tempfile.gettempdir()) / f"omr-bench-replay-{int(seconds)}s.mcap"
    if not path.exists():  # kept between runs: writing an hour takes minutes
        subprocess.run([sys.executable, str(ROOT / "bench" / "synth_log.py"), str(path) + ".tmp", str(seconds)],
                       check=True)
        os.replace(str(path) + ".tmp", path)

    def measure(script):
        out = subprocess.run([sys.executable, "-c", script, str(path)], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.split()
        count, elapsed, rss_kib = int(out[0]), float(out[1]), int(out[2])
        return count / elapsed, rss_kib / 1024.0

    ours_rate, ours_mem = measure(_READ_OURS)
    base_rate, base_mem = measure(_READ_BASELINE)
    label = f"{seconds / 3600:g} h" if seconds >= 3600 else f"{seconds:g} s"
    return [(f"replay report, {label} at 1 kHz: messages/s", ours_rate, base_rate,
             "mcap make_reader loop + json.loads", ">= 200000"),
            ("  peak memory [MB]", ours_mem, base_mem, "mcap make_reader loop + json.loads", "<= 300")]


@section
def daemon_loaded():
    """The daemon's timing with two busy processes beside it (SCHED_FIFO where allowed)."""
    _private_localcan()
    seconds = 20.0
    loaded = _daemon_run(seconds, True, "bench-loaded", burners=2)
    quiet = _daemon_run(seconds, True, "bench-quiet")
    ticks = lambda r: r["ticks"] + r["skipped_ticks"]  # noqa: E731
    return [
        (f"daemon 1 kHz {seconds:g} s, 2 busy processes: deadline misses [%]",
         100.0 * loaded["deadline_misses"] / ticks(loaded), 100.0 * quiet["deadline_misses"] / ticks(quiet),
         "same, no load", "<= 0.1"),
        ("  wake-up lateness p99 [us]", loaded["wake_latency_us"]["p99"], quiet["wake_latency_us"]["p99"],
         "same, no load", "<= 100"),
        ("  compute p99 [us]", loaded["compute_us"]["p99"], quiet["compute_us"]["p99"], "same, no load", "<= 100"),
        ("  frames lost", loaded["frames"]["dropped"], quiet["frames"]["dropped"], "same, no load", "0"),
    ]


def main(names) -> int:
    rows = []
    for name in names or SECTIONS:
        if name not in SECTIONS:
            print(f"bench: unknown section {name!r} (known: {', '.join(SECTIONS)})", file=sys.stderr)
            return 2
        print(f"... {name}", file=sys.stderr, flush=True)
        rows.extend(SECTIONS[name]())
    header = ("figure", "ours (median)", "baseline (median)", "ours/baseline", "baseline", "target")
    table = [header]
    for figure, value, base, base_name, target in rows:
        ratio = f"{value / base:.2f}" if base and value else "-"
        fmt = lambda x: "-" if x is None else (f"{x:.3g}" if isinstance(x, float) else str(x))  # noqa: E731
        table.append((figure, fmt(value), fmt(base), ratio, base_name, target))
    widths = [max(len(r[i]) for r in table) for i in range(len(header))]
    for n, row in enumerate(table):
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
        if n == 0:
            print("  ".join("-" * w for w in widths))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
