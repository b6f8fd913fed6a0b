"""The pre-flight check of the boards: a phase of the daemon's loop before ARMING, and check-boards.

:class:`Preflight` ticks on the loop like the other pre-run phases (the
hardware component reads and logs every frame): at its first tick it asks
every board for Get_Version, Get_Error, its bus voltage and temperatures (RTR)
and, with an endpoints file, reads the settings of
:mod:`omr_rt.boards.board_settings` by RxSdo; over ``window_s`` it counts the
estimates, heartbeats and bits on the bus (through the component's tap);
then it waits at most ``answer_timeout_s`` more for answers, asking again for
what is missing, and judges (:mod:`omr_rt.boards.judge`). A board's message
period is the median of the intervals between its frames' bus timestamps: a
stall of the host (or of a simulator) lengthens one interval, a board set to
10 ms lengthens them all; a window whose periods would refuse is measured
again, up to :data:`MEASUREMENTS` windows (a stall as long as the window is
not a board's setting; a setting fails every time). In lockstep the
boards send on the host's torques only: periods and bus load are not
measured. The lines are in ``lines``; ``refused`` are those that stop arming.
"""

from __future__ import annotations

import math
import statistics

from ..canbus import cansimple as cs
from ..canbus.budget import frame_bits
from ..canbus.frames import FLAG_RTR
from ..errors import ConfigError
from . import judge
from .board_settings import judge_settings, paths_to_read

ASK_AGAIN_S = 0.2
MEASUREMENTS = 3
ASKED = (cs.GetVersion.CMD, cs.ErrorStatus.CMD, cs.BusVoltageCurrent.CMD, cs.GetTemperature.CMD)


class PreflightError(ConfigError):
    """A board is not fit to arm (exit code 2, nothing armed)."""


class Preflight:
    name = "PREFLIGHT"

    def __init__(self, hw, config, endpoints=None, window_s: float | None = None, lockstep: bool = False,
                 answer_timeout_s: float = 0.5):
        self.hw, self.config, self.endpoints, self.lockstep = hw, config, endpoints, lockstep
        self.window_s = 0.0 if lockstep else (config.boards.preflight_window_s if window_s is None else window_s)
        self.answer_timeout_s = answer_timeout_s
        self.over = False
        self.lines: list[judge.Line] = []
        self.asked = {n: 0 for n in hw.node_ids}  # Get_Version requests per node
        self.bits = 0
        self.foreign: set[int] = set()
        self._paths = [p for p in paths_to_read() if endpoints is not None and p in endpoints]
        self._last_ask = -math.inf
        self._tap = None
        self.window_end = None  # (t, now, encoder counts, heartbeat counts, bits) when the window closed
        self.measurements = 0  # windows measured
        self.stamps = {(n, cmd): [] for n in hw.node_ids for cmd in (cs.EncoderEstimates.CMD, cs.Heartbeat.CMD)}

    @property
    def refused(self) -> list[judge.Line]:
        return [line for line in self.lines if line.verdict == "refuse"]

    # -- the phase ---------------------------------------------------------------------------------

    def tick(self, tick: int, t: float, now: float) -> None:
        hw = self.hw
        if tick == 0:
            self._tap, hw.tap = hw.tap, self._counting_tap
            for board in hw.reports:
                board.versions.clear(), board.sdo.clear()
            self._open_window(t, now)
        if t - self._last_ask >= ASK_AGAIN_S and t < self.t0 + self.window_s + self.answer_timeout_s:
            self._ask(first=tick == 0)
            self._last_ask = t
        if t - self.t0 >= self.window_s and self.window_end is None:
            self.window_end = (t, now, hw.encoder_counts(), tuple(a.heartbeat_count for a in hw.feedback),
                               self.bits)
            self.measurements += 1
            if self.measurements < MEASUREMENTS and self._periods_refused():
                self._open_window(t, now)  # once more: a stall, or the board's setting?
        waited = t - self.t0 >= self.window_s + self.answer_timeout_s
        if self.window_end is not None and (waited or not self._missing()):
            hw.tap, self._tap = self._tap, None
            self.lines = self._judge()
            self.over = True

    def _open_window(self, t: float, now: float) -> None:
        hw = self.hw
        self.t0, self.now0, self.window_end, self.bits = t, now, None, 0
        self.counts0 = hw.encoder_counts()
        self.heartbeats0 = tuple(a.heartbeat_count for a in hw.feedback)
        for stamps in self.stamps.values():
            stamps.clear()

    def _periods_refused(self) -> bool:
        return any(line.verdict == "refuse" for line in self._period_lines())

    def after(self, tick: int, next_tick: int, lateness_s: float, compute_s: float, missed: int) -> None:
        """Nothing after the tick: the phase's frames go out in ``tick`` (the component's sends)."""

    def _counting_tap(self, direction: int, records, stamp) -> None:
        closed = self.window_end is not None
        for record in records:
            ident, flags, dlc = (record[1], record[2], record[3]) if direction == 0 else record[:3]
            if closed:
                break
            self.bits += frame_bits(0 if flags & FLAG_RTR else dlc)
            if direction == 0 and not flags & FLAG_RTR:
                node, cmd = ident >> 5, ident & 0x1F
                stamps = self.stamps.get((node, cmd))
                if stamps is not None:
                    stamps.append(record[0])
                elif cmd == cs.Heartbeat.CMD and node not in self.hw.axes:
                    self.foreign.add(node)
        self._tap(direction, records, stamp)

    def period(self, node: int, cmd: int, count: int, span: float) -> float:
        """The median interval between the frames' bus timestamps [s]; inf when none came; from the count
        over the span when the bus gives no timestamps."""
        stamps = self.stamps[(node, cmd)]
        if len(stamps) >= 3 and all(s > 0 for s in stamps):
            return statistics.median(b - a for a, b in zip(stamps, stamps[1:]))
        return span / count if count else math.inf

    # -- asking ------------------------------------------------------------------------------------------

    def _missing(self) -> dict[int, list]:
        """Per node, what has not been answered: command ids and endpoint paths."""
        out = {}
        for board in self.hw.reports:
            need = []
            if not board.versions:
                need.append(cs.GetVersion.CMD)
            if board.active_errors < 0:
                need.append(cs.ErrorStatus.CMD)
            if not math.isfinite(board.bus_voltage_v):
                need.append(cs.BusVoltageCurrent.CMD)
            if not math.isfinite(board.motor_temperature_c):
                need.append(cs.GetTemperature.CMD)
            need += [p for p in self._paths if self.endpoints[p].id not in board.sdo]
            if need:
                out[board.node_id] = need
        return out

    def _ask(self, first: bool) -> None:
        hw = self.hw
        wanted = {n: list(ASKED) + self._paths for n in hw.node_ids} if first else self._missing()
        for node, items in wanted.items():
            for item in items:
                if isinstance(item, int):
                    hw.request(node, item)
                    self.asked[node] += item == cs.GetVersion.CMD
                else:
                    hw.send_message(node, cs.RxSdo(cs.SdoOpcode.READ, self.endpoints[item].id))

    # -- judging ------------------------------------------------------------------------------------------

    def _judge(self) -> list[judge.Line]:
        hw, cfg = self.hw, self.config
        _, now1, _, heartbeats1, bits1 = self.window_end
        span = now1 - self.now0
        measured = not self.lockstep and span > 0
        lines = []
        periods = self._period_lines()
        for k, (axis, board) in enumerate(zip(hw.feedback, hw.reports)):
            node = axis.node_id
            heartbeats = heartbeats1[k] - self.heartbeats0[k]
            lines += judge.presence(node, len(board.versions), self.asked[node], heartbeats or axis.heartbeat_count)
            version = board.versions[0][0] if board.versions else None
            lines += judge.firmware(node, version)
            lines += judge.errors(node, board.active_errors, board.disarm_reason)
            lines += [line for line in periods if line.node == node]
            lines += judge.telemetry(node, board, cfg.safety)
            if axis.axis_state == cs.AxisState.CLOSED_LOOP_CONTROL:
                lines.append(judge.Line(node, "state", "CLOSED_LOOP_CONTROL", "warn",
                                        "armed already: is another host driving it?"))
            lines += self._settings(node, board, version)
        lines += judge.bus_load(bits1 / span / cfg.can.bitrate if measured else None, round(span, 3),
                                cfg.can.bitrate)
        lines += judge.foreign_nodes(self.foreign)
        if self.endpoints is None:
            lines.append(judge.Line(None, "settings", "not read", "info",
                                    "no [boards] endpoints_json: the watchdog, the velocity limiter and the limits "
                                    "are not checked"))
        return lines

    def _period_lines(self) -> list[judge.Line]:
        """The encoder and heartbeat periods of the window just closed, judged."""
        hw, cfg = self.hw, self.config
        _, now1, counts1, heartbeats1, _ = self.window_end
        span = now1 - self.now0
        measured = not self.lockstep and span > 0
        hb_measured = measured and span >= 2 * cfg.boards.heartbeat_period_s
        lines = []
        for k, axis in enumerate(hw.feedback):
            node = axis.node_id
            estimates, heartbeats = counts1[k] - self.counts0[k], heartbeats1[k] - self.heartbeats0[k]
            lines += judge.encoder_period(node, self.period(node, cs.EncoderEstimates.CMD, estimates, span)
                                          if measured else None, cfg.boards.encoder_period_s,
                                          cfg.daemon.max_encoder_age_s, cfg.daemon.max_encoder_loss)
            lines += judge.heartbeat_period(node, self.period(node, cs.Heartbeat.CMD, heartbeats, span)
                                            if hb_measured else None, cfg.boards.heartbeat_period_s,
                                            cfg.daemon.heartbeat_timeout_s)
        return lines

    def _settings(self, node: int, board, version) -> list[judge.Line]:
        endpoints = self.endpoints
        if endpoints is None:
            return []
        if version is not None and version.fw_version != endpoints.fw_version:
            return [judge.Line(node, "settings", f"endpoints file for {endpoints.fw_version}", "refuse",
                               f"the board runs {version.fw_version}, and endpoint ids change between firmware "
                               f"versions: give [boards] endpoints_json the flat_endpoints.json of "
                               f"{version.fw_version}")]
        values = {}
        for path in self._paths:
            answer = board.sdo.get(endpoints[path].id)
            if answer is not None:
                values[path] = endpoints[path].unpack(answer[0].ljust(4, b"\0"))
        return judge_settings(node, values, self.config)


def format_table(lines) -> str:
    """The lines as a table for a terminal."""
    rows = [("node", "check", "value", "verdict", "what to do")]
    rows += [("bus" if line.node is None else str(line.node), line.check, line.value, line.verdict.upper()
              if line.verdict in ("warn", "refuse") else line.verdict, line.detail) for line in lines]
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    return "\n".join("  ".join(cell.ljust(w) for cell, w in zip(row[:4], widths)) + ("  " + row[4] if row[4] else "")
                     for row in rows)
