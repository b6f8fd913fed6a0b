"""Live tuning: a ``set-parameter`` request checked as the config file is, and against condition (14).

The command server runs :func:`tuned` on the ``controller`` object of a
request (:func:`~omr_rt.commands.protocol.parameters_of`): the new values
merged into the running ``[controller]`` section and checked by the config's
own rule (:func:`~omr_rt.config.checks.check_controller`). New bounds or
delta move condition (14)'s interval, so :func:`bounds_refusal` asks whether
the reference that runs keeps it: a hold does (zero lies in the dead zone);
a shaped source (velocity, goal, path, stop) does if its velocity lies
inside the new interval now, since the loop re-plans it within the new
limits; an analytic trajectory was checked over its whole run for the old
interval, so it is refused until it has ended. The configured trajectories
must keep (14) as at the daemon's start (:class:`~omr_rt.commands.references.References`).
"""

from __future__ import annotations

import dataclasses

from ..config import Config
from ..config.checks import check_controller
from ..config.schema import AXES, ControllerConfig
from ..errors import ConfigError, TrajectoryError
from .protocol import APPLIED, Command, CommandError, Status
from .references import References

SHAPED = ("hold", "velocity", "goal", "path", "stop", "none")


def controller_values(c: ControllerConfig) -> dict[str, list]:
    """The values a set-parameter can change, as they act: the gains kP, kD (from omega_n, xi where
    the config gives those), the bounds [m/s, m/s, rad/s], delta and lambda."""
    kp, kd = c.gains
    return {"kp": list(kp), "kd": list(kd), "lower_bounds": list(c.lower_bounds),
            "upper_bounds": list(c.upper_bounds), "delta": list(c.delta), "lambda": list(c.lambda_)}


def tuned(config: Config, changes: dict[str, tuple]) -> Config:
    """``config`` with the [controller] ``changes``; CommandError with the config's own line if refused."""
    c = config.controller
    fields = {("lambda_" if key == "lambda" else key): value for key, value in changes.items()}
    if {"kp", "kd"} & fields.keys() and {"omega_n", "xi"} & fields.keys():
        raise CommandError("set-parameter: give kp and kd, or omega_n and xi, not both")
    if {"kp", "kd"} & fields.keys():
        kp, kd = c.gains
        fields.setdefault("kp", kp)
        fields.setdefault("kd", kd)
    elif {"omega_n", "xi"} & fields.keys():
        fields.update(kp=None, kd=None)
    new = config.replace(controller=dataclasses.replace(c, **fields))
    try:
        check_controller(new)
    except ConfigError as exc:
        raise CommandError(f"set-parameter: {exc}") from None
    return new


def bounds_refusal(source: str, velocity, c: ControllerConfig) -> str | None:
    """Why new bounds or delta ``c`` cannot take over from a reference of ``source`` moving at
    ``velocity`` [m/s, m/s, rad/s] now (None: they can)."""
    if source not in SHAPED:
        return (f"set-parameter: bounds and delta change condition (14), which was checked for the whole "
                f"{source} that runs; stop it or wait until it has ended")
    low, high = c.reference_interval
    for axis, v, lo, hi in zip(AXES, velocity, low, high):
        if not lo - 1e-9 <= v <= hi + 1e-9:
            return (f"set-parameter: the reference moves at {v:.4g} on {axis}, outside the new interval "
                    f"[{lo:.4g}, {hi:.4g}] of condition (14); slow down first")
    return None


def rows_of(c: ControllerConfig) -> tuple:
    """The six vectors the loop applies (protocol.APPLIED), as the command's rows."""
    values = controller_values(c)
    return tuple(tuple(values[key]) for key in APPLIED)


class Tuning:
    """The command server's view of the running [controller] section, and the check of a change."""

    def __init__(self, config: Config):
        self.config = config

    def command(self, changes: dict[str, tuple], status: Status | None) -> tuple[Command, Config, References | None]:
        """(the command for the loop, the config it makes, new References if the bounds moved)."""
        new = tuned(self.config, changes)
        old_c, new_c = self.config.controller, new.controller
        references = None
        if (old_c.lower_bounds, old_c.upper_bounds, old_c.delta) != (new_c.lower_bounds, new_c.upper_bounds,
                                                                     new_c.delta):
            if status is not None and status.state in ("HOLD", "RUNNING"):
                why = bounds_refusal(status.source, status.reference_velocity, new_c)
                if why:
                    raise CommandError(why)
            try:
                references = References(new)  # the configured trajectories keep (14), as at the start
            except (TrajectoryError, ConfigError) as exc:
                raise CommandError(f"set-parameter: the configured trajectory {new.trajectory.name} would break "
                                   f"it: {exc}") from None
        return Command("set-parameter", (), False, rows_of(new_c)), new, references
