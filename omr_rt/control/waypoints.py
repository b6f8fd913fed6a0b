"""Waypoints from text: a CSV of ``t,x,y,phi`` or ``x,y,phi`` rows, or a JSON list of such lists.

Pure (text in, waypoints out); the config loader and the command client read
the files. Positions in m, m, rad; times in s from the start of the path,
increasing. Errors are :class:`~omr_rt.errors.TrajectoryError` with one line
naming the file and the line (CSV) or the waypoint (JSON).
"""

from __future__ import annotations

import json
import math

from ..errors import TrajectoryError

MAX_WAYPOINTS = 10_000


def check_waypoints(rows, where: str) -> tuple[bool, list[tuple[float, ...]]]:
    """(timed, waypoints) from rows of 3 (x, y, phi) or 4 (t, x, y, phi) numbers; ``where(k)``
    names row k in an error."""
    if not rows:
        raise TrajectoryError(f"{where(None)}: no waypoints")
    if len(rows) > MAX_WAYPOINTS:
        raise TrajectoryError(f"{where(None)}: {len(rows)} waypoints, at most {MAX_WAYPOINTS}")
    width = len(rows[0])
    if width not in (3, 4):
        raise TrajectoryError(f"{where(0)}: a waypoint is x,y,phi or t,x,y,phi; got {width} values")
    out, last_t = [], -math.inf
    for k, row in enumerate(rows):
        if len(row) != width:
            raise TrajectoryError(f"{where(k)}: {len(row)} values where the first waypoint has {width}")
        values = []
        for value in row:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise TrajectoryError(f"{where(k)}: {value!r} is not a finite number")
            values.append(float(value))
        if width == 4:
            if values[0] < 0 or values[0] <= last_t:
                raise TrajectoryError(f"{where(k)}: times must be >= 0 and increasing, got t = {values[0]:g}")
            last_t = values[0]
        out.append(tuple(values))
    return width == 4, out


def parse_waypoints(text: str, name: str = "<waypoints>") -> tuple[bool, list[tuple[float, ...]]]:
    """(timed, waypoints) of a CSV or JSON text; a CSV may have one header line and ``#`` comments."""
    if text.lstrip().startswith("["):
        try:
            rows = json.loads(text)
        except json.JSONDecodeError as exc:
            raise TrajectoryError(f"{name}: line {exc.lineno}: not valid JSON: {exc.msg}") from None
        if not isinstance(rows, list) or not all(isinstance(r, list) for r in rows):
            raise TrajectoryError(f"{name}: a JSON path is a list of [x, y, phi] or [t, x, y, phi] lists")
        return check_waypoints(rows, lambda k: name if k is None else f"{name}: waypoint {k + 1}")
    rows, lines = [], []
    for number, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.split(",")]
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            if not rows and all(c.replace("_", "").isalpha() for c in cells):
                continue  # a header line (t,x,y,phi)
            raise TrajectoryError(f"{name}: line {number}: not numbers: {line!r}") from None
        lines.append(number)
    return check_waypoints(rows, lambda k: name if k is None else f"{name}: line {lines[k]}")
