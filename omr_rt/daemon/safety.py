"""The safety monitor: is the data the loop is about to use good enough to act on?

Each tick, before the controller runs, :meth:`SafetyMonitor.check` reads the
hardware component's feedback and raises
:class:`~omr_rt.errors.ControlFault` on the first of:

- an axis's newest estimate older than ``max_encoder_age_s``;
- an axis error reported in a heartbeat;
- an axis out of closed loop (a quiet disarm shows there first);
- no heartbeat for ``heartbeat_timeout_s`` (a board can lose its heartbeat task
  while its encoder messages still arrive);
- more than ``max_inconsistent_per_s`` estimates of one node in the last second
  that did not fit its motion (a second board with its node id, a corrupt link);
- estimates lost: over about a second, more than ``max_encoder_loss`` of those
  due from the boards did not arrive (late ones make up for their tick; lost
  ones do not). Sporadic loss rides through and is counted in ``stale_ticks``;
- CAN sends failing (after their retries) for longer than ``max_send_failure_s``:
  a torque that does not reach the boards is no control.

In lockstep, wall-clock ages mean nothing (simulated time stands still between
ticks): the age checks are off and a missing estimate is the lockstep clock's
timeout instead. Pure bookkeeping on numbers: real-time safe.
"""

from __future__ import annotations

from ..canbus.cansimple import AxisState
from ..canbus.odrive_enums import axis_state_name, describe_error
from ..errors import ControlFault

_CLOSED_LOOP = AxisState.CLOSED_LOOP_CONTROL


class SafetyMonitor:
    def __init__(self, max_encoder_age_s: float, heartbeat_timeout_s: float, max_inconsistent_per_s: int,
                 max_encoder_loss: float, period_s: float, estimates_per_tick: float, check_ages: bool = True,
                 max_send_failure_s: float = 0.02):
        self.max_encoder_age_s = max_encoder_age_s
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.max_inconsistent_per_s = max_inconsistent_per_s
        self.max_encoder_loss = max_encoder_loss
        self.period_s = period_s
        self.estimates_per_tick = estimates_per_tick  # due from all boards together
        self.check_ages = check_ages
        self.max_send_failure_s = max_send_failure_s
        self.stale_ticks = 0  # ticks where some axis had no new estimate
        self.loss = 0.0  # fraction of the estimates due that were lost, averaged over about a second
        self._seen: tuple[int, ...] | None = None  # encoder counts at the last check

    @classmethod
    def from_config(cls, config, lockstep: bool) -> "SafetyMonitor":
        d = config.daemon
        period = 1.0 / d.rate_hz
        boards = config.boards.encoder_period_s or period
        return cls(d.max_encoder_age_s, d.heartbeat_timeout_s, d.max_inconsistent_per_s, d.max_encoder_loss,
                   period, len(config.can.node_ids) * period / boards, check_ages=not lockstep,
                   max_send_failure_s=d.max_send_failure_s)

    def check(self, feedback, now: float, send_failing_s: float = 0.0, send_error: str = "") -> None:
        """Raise ControlFault if any axis's data is unsafe to act on, or the commands do not reach
        the boards (``send_failing_s``: how long sends have been failing) -- see the module docstring."""
        if send_failing_s > self.max_send_failure_s:
            raise ControlFault(f"CAN sends failing for {send_failing_s * 1e3:.0f} ms "
                               f"(limit {self.max_send_failure_s * 1e3:.0f} ms): {send_error}")
        ages = self.check_ages
        for axis in feedback:
            if ages and now - axis.encoder_time > self.max_encoder_age_s:
                raise ControlFault(f"encoder data of node {axis.node_id} is {(now - axis.encoder_time) * 1e3:.1f} ms "
                                   f"old (limit {self.max_encoder_age_s * 1e3:.1f} ms)")
            if axis.axis_error:
                raise ControlFault(f"node {axis.node_id} reports axis error {describe_error(axis.axis_error)}")
            if axis.axis_state != _CLOSED_LOOP:
                raise ControlFault(f"node {axis.node_id} left closed loop (axis state "
                                   f"{axis_state_name(axis.axis_state)})")
            if ages and now - axis.heartbeat_time > self.heartbeat_timeout_s:
                raise ControlFault(f"no heartbeat from node {axis.node_id} for "
                                   f"{(now - axis.heartbeat_time) * 1e3:.0f} ms")
            if axis.inconsistent_burst(self.max_inconsistent_per_s, 1.0, now):
                raise ControlFault(f"inconsistent encoder data on node {axis.node_id}: more than "
                                   f"{self.max_inconsistent_per_s} estimates in 1 s did not fit its motion "
                                   "(a second board with this node id, or a corrupt link)")
        counts = tuple(axis.encoder_count for axis in feedback)
        seen, self._seen = self._seen, counts
        if not ages or seen is None:
            return
        new = sum(counts) - sum(seen)
        self.stale_ticks += any(c == s for c, s in zip(counts, seen))
        # estimates received against those due, averaged over about a second (a first-order
        # filter with a 1 s time constant): late estimates make up for their tick, lost ones do not
        self.loss += (1.0 - new / self.estimates_per_tick - self.loss) * self.period_s
        if self.loss > self.max_encoder_loss:
            raise ControlFault(f"encoder loss {self.loss:.0%} of estimates over the last second "
                               f"(limit {self.max_encoder_loss:.0%})")
