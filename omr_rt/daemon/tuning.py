"""Live tuning in the loop: a ``set-parameter`` the command server accepted, applied at a tick boundary.

The controller object is rebuilt with the new [controller] values
(:func:`~omr_rt.control.controllers.make_controller`, the same model and
kind) and swapped into the :class:`~omr_rt.control.step.ControlStep`
between two ticks; new bounds or delta move the references' limits and make
a shaped motion re-plan within them. The server checked the values and
condition (14) against the loop's last status; the loop checks (14) again
against its present reference (a command may have come between), refusing
with an event. Every change is an event with the old and the new values.
Runs in a phase's ``after`` (after the tick's write): a few microseconds
to tens of them, once.
"""

from __future__ import annotations

import dataclasses
import json

from ..commands.parameters import bounds_refusal, controller_values
from ..commands.protocol import APPLIED, Command
from ..control.controllers import make_controller


def retune(crew, command: Command, motion=None) -> bool:
    """Apply ``command`` (set-parameter: the APPLIED rows); ``motion``: the armed reference, if any.
    False (and a command-refused event) where (14) forbids it now."""
    references, step = crew.references, crew.step
    old = references.config.controller
    new_values = dict(zip(APPLIED, command.waypoints))
    new = dataclasses.replace(old, kp=new_values["kp"], kd=new_values["kd"], lower_bounds=new_values["lower_bounds"],
                              upper_bounds=new_values["upper_bounds"], delta=new_values["delta"],
                              lambda_=new_values["lambda"])
    limits_moved = (old.lower_bounds, old.upper_bounds, old.delta) != (new.lower_bounds, new.upper_bounds, new.delta)
    if limits_moved and motion is not None:
        why = bounds_refusal(motion.source, motion.state.qdot, new)
        if why:
            crew.event("warning", "command-refused", why)
            return False
    controller = step.controller
    step.controller = make_controller(controller.name, controller.model, new)
    references.relimit(new)
    if limits_moved and motion is not None:
        motion.relimit(references.commands, references.stopping)
    before, after = controller_values(old), controller_values(new)
    changed = {key: {"old": before[key], "new": after[key]} for key in before if before[key] != after[key]}
    crew.event("info", "parameters", json.dumps(changed))
    return True
