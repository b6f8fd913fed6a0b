"""What ``omr-rt identify`` reports: the JSON object, the text table and the [robot] TOML.

Keys are the config's: ``mass_kg``, ``body_inertia_kg_m2``, ``wheel_inertia_kg_m2``,
``viscous_friction_nm_s_per_rad`` and ``coulomb_friction_nm`` of [robot] (which
[plant] overrides; per wheel: ``value`` [b1, b2, b3], ``ci95`` [[low1, low2,
low3], [high1, high2, high3]]), and ``torque_delay_s``, each {"value", "ci95"}.
Pure: an :class:`~omr_rt.identification.identify.Identification` in, text and
dicts out.
"""

from __future__ import annotations

from .identify import Identification
from .regressor import PARAMETERS

ROBOT_KEYS = ("mass_kg", "body_inertia_kg_m2", "wheel_inertia_kg_m2")
FRICTION_KEYS = ("viscous_friction_nm_s_per_rad", "coulomb_friction_nm")
GEOMETRY_KEYS = ("wheel_radius_m", "wheel_distance_m", "wheel_angles_deg")


def _indices(name: str) -> list[int]:
    return [j for j, (n, _, _) in enumerate(PARAMETERS) if n == name]


def parameters(result: Identification) -> dict:
    """{key: {"value": v, "ci95": [low, high]}}, a list per wheel for the friction keys."""
    fit, out = result.fit, {}
    for name in dict.fromkeys(n for n, _, _ in PARAMETERS):
        idx = _indices(name)
        value, low, high = fit.values[idx], fit.low[idx], fit.high[idx]
        if len(idx) == 1:
            out[name] = {"value": float(value[0]), "ci95": [float(low[0]), float(high[0])]}
        else:
            out[name] = {"value": value.tolist(), "ci95": [low.tolist(), high.tolist()]}
    return out


def summary(result: Identification) -> dict:
    """The ``--json`` object: the parameters, the residual [N m], the condition number, and how
    much data went in."""
    fit, reg = result.fit, result.regression
    return {
        **parameters(result),
        "residual": result.residual_nm,
        "relative_residual": fit.relative_residual,
        "condition_number": fit.condition_number,
        "equations": fit.rows,
        "left_out": int(len(reg.u) - fit.rows),
        "intervals": reg.intervals,
        "logs": list(result.runs),
    }


def format_table(result: Identification) -> str:
    """The parameters beside the logs' nominal [robot] values, then the fit's figures."""
    fit, robot = result.fit, result.robot
    lines = [f"{'parameter':44} {'value':>12} {'95 % interval':>27} {'nominal [robot]':>16}"]
    for j, (name, wheel, unit) in enumerate(PARAMETERS):
        label = name if wheel is None else f"{name} [{wheel + 1}]"
        nominal = getattr(robot, name, None)
        if nominal is not None and wheel is not None:
            nominal = nominal[wheel]
        change = "" if nominal is None else f"{nominal:>10.4g}"
        if nominal:
            change += f" {100 * (fit.values[j] / nominal - 1):+5.1f} %"
        lines.append(f"{label:44} {fit.values[j]:>12.5g} [{fit.low[j]:>12.5g}, {fit.high[j]:>12.5g}] {change}")
    reg = result.regression
    lines.append(f"residual {result.residual_nm:.3g} N m RMS ({fit.relative_residual:.2%} of the torques), "
                 f"condition number {fit.condition_number:.3g}, {fit.rows} equations "
                 f"({len(reg.u) - fit.rows} left out as outliers) from {reg.intervals} intervals of "
                 f"{len(result.runs)} log(s)")
    return "\n".join(lines)


def robot_toml(result: Identification) -> str:
    """A [robot] section the daemon and the simulator take as it is: the identified mass,
    inertias and wheel friction (which the controller then cancels), and the geometry the fit
    took as known; the 95 % intervals as comments."""
    fit, robot = result.fit, result.robot
    params = parameters(result)

    def number(x) -> str:
        return repr(float(x))

    def vector(v) -> str:
        return "[" + ", ".join(number(x) for x in v) + "]"

    lines = [f"# identified by omr-rt identify from {', '.join(result.runs)}",
             f"# residual {result.residual_nm:.3g} N m RMS, condition number {fit.condition_number:.3g}",
             "[robot]"]
    for key in ROBOT_KEYS + FRICTION_KEYS:
        value, (low, high) = params[key]["value"], params[key]["ci95"]
        if key in FRICTION_KEYS:  # a friction estimate below zero is zero within its interval (the config
            value = [max(0.0, v) for v in value]  # refuses a negative one)
            short = lambda v: "[" + ", ".join(f"{x:.4g}" for x in v) + "]"  # noqa: E731
            text, interval = vector(value), f"[{short(low)}, {short(high)}]"
        else:
            text, interval = number(value), f"[{low:.6g}, {high:.6g}]"
        lines.append(f"{key} = {text}  # 95 %: {interval}")
    lines += [f"{key} = {vector(getattr(robot, key)) if key == 'wheel_angles_deg' else number(getattr(robot, key))}"
              for key in GEOMETRY_KEYS]
    return "\n".join(lines) + "\n"
