"""Reading a configuration: TOML text -> checked, frozen :class:`~omr_rt.config.schema.Config`.

Layers follow cantools' ``load_file -> load_string -> from_dict``: only
:func:`load_file` touches the file system (and refuses what is not a regular
file of at most :data:`MAX_BYTES`); :func:`from_dict` is pure, so tests and
tools build a config from a dict. A key that is not a field is refused, every
value is type-checked here, and :func:`~omr_rt.config.checks.validate` checks
the rules across fields. Errors are one line naming the section and key.

Keys that moved to another section (:data:`MOVED`) are still read where they
were, for one release, with a warning in ``Config.warnings``; a key whose
shape changed on the way is given a function that reshapes the old value.
"""

from __future__ import annotations

import dataclasses
import math
import os
import stat
import tomllib
import types
import typing
from pathlib import Path

from ..control.waypoints import parse_waypoints
from ..errors import ConfigError, TrajectoryError
from .checks import validate
from .schema import SECTIONS, Config

MAX_BYTES = 1 << 20  # a config is a page of TOML; more is a mistake (or /dev/zero)
# TOML keys that are Python keywords are spelled without the underscore
_KEY_ALIASES = {"lambda": "lambda_"}


def _per_wheel(value):
    """One number for all wheels, as the per-wheel list [v, v, v] that replaced it."""
    return [value] * 3 if isinstance(value, (int, float)) and not isinstance(value, bool) else value


# (old section, key) -> new section, or (new section, reshape of the old value); the old place is
# read until the next release
MOVED = {("firmware_sim", "encoder_period_s"): "boards", ("firmware_sim", "heartbeat_period_s"): "boards",
         ("firmware_sim", "viscous_friction_nm_s_per_rad"): ("plant", _per_wheel)}
_INTERNAL = ("source", "text", "warnings")


def _convert(where: str, hint, value):
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None:
            return None
        return _convert(where, next(a for a in args if a is not type(None)), value)
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a table, got {value!r}")
        return _build(where, hint, value)
    if origin is tuple:
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ConfigError(f"{where}: expected a list of {len(args)} numbers, got {value!r}")
        return tuple(_convert(f"{where}[{i}]", a, v) for i, (a, v) in enumerate(zip(args, value)))
    if origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        return [_convert(f"{where}[{i}]", args[0], v) for i, v in enumerate(value)]
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    expected = {int: "an integer", bool: "true or false", str: "a string"}.get(hint)
    if expected is None:
        raise TypeError(f"unsupported config type {hint!r} at {where}")  # a programming error
    if not isinstance(value, hint) or (hint is int and isinstance(value, bool)):
        raise ConfigError(f"{where}: expected {expected}, got {value!r}")
    return value


def _build(where: str, cls: type, table: dict):
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.name not in _INTERNAL}
    kwargs = {}
    for key, value in table.items():
        name = _KEY_ALIASES.get(key, key)
        if name not in names:
            known = ", ".join(sorted(k.rstrip("_") for k in names))
            raise ConfigError(f"[{where}] unknown key '{key}' (known: {known})")
        kwargs[name] = _convert(f"{where}.{key}" if where else key, hints[name], value)
    return cls(**kwargs)


def _move_keys(data: dict) -> tuple[dict, list[str]]:
    """Keys found where they used to be, put where they are now; with a warning each."""
    data = {section: dict(table) if isinstance(table, dict) else table for section, table in data.items()}
    warnings = []
    for (old, key), move in MOVED.items():
        new, reshape = (move, None) if isinstance(move, str) else move
        table = data.get(old)
        if not isinstance(table, dict) or key not in table:
            continue
        target = data.setdefault(new, {})
        if not isinstance(target, dict):
            continue  # [new] is not a table: the build names it
        if key in target:
            raise ConfigError(f"[{old}] {key} moved to [{new}] {key}; give it once, in [{new}]")
        value = table.pop(key)
        target[key] = reshape(value) if reshape else value
        shape = f" (read as {target[key]!r})" if reshape else ""
        warnings.append(f"[{old}] {key} is now [{new}] {key}{shape}; the old place is read until the next release")
    return data, warnings


def from_dict(data: dict, source: str = "<dict>") -> Config:
    """Build and validate a :class:`Config` from parsed TOML (pure)."""
    try:
        for key in data:
            if key not in SECTIONS:
                raise ConfigError(f"unknown section [{key}] (known: {', '.join(sorted(SECTIONS))})")
        data, warnings = _move_keys(data)
        config = dataclasses.replace(_build("", Config, data), source=source, warnings=tuple(warnings))
        validate(config)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return config


def load_string(text: str, source: str = "<string>") -> Config:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc
    return dataclasses.replace(from_dict(data, source), text=text)


def load_file(path: str | Path) -> Config:
    path = Path(path)
    try:
        # O_NONBLOCK: opening a FIFO must not wait for a writer; fstat then refuses it
        with os.fdopen(os.open(path, os.O_RDONLY | os.O_NONBLOCK), "rb") as fh:
            info = os.fstat(fh.fileno())
            if not stat.S_ISREG(info.st_mode):
                raise ConfigError(f"cannot read config {path}: not a regular file")
            if info.st_size > MAX_BYTES:
                raise ConfigError(f"cannot read config {path}: {info.st_size} bytes, more than {MAX_BYTES}")
            raw = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read config {path}: {exc.strerror}") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"cannot read config {path}: not UTF-8 text") from exc
    return load_string(text, str(path))


def load_waypoints(config: Config) -> tuple[bool, list[tuple[float, ...]]]:
    """The waypoints of [trajectory.path] file (relative to the config file's folder): (timed, rows).
    A malformed file is a ConfigError naming its line."""
    path = Path(config.trajectory.path.file)
    if not path.is_absolute() and Path(config.source).is_file():
        path = Path(config.source).resolve().parent / path
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"[trajectory.path] file: cannot read {path}: {getattr(exc, 'strerror', None) or exc}") \
            from exc
    try:
        return parse_waypoints(text, str(path))
    except TrajectoryError as exc:
        raise ConfigError(f"[trajectory.path] {exc}") from None


def default_path() -> Path:
    """config/omr.toml of the source tree."""
    return Path(__file__).resolve().parents[2] / "config" / "omr.toml"


def load(path: str | Path | None) -> Config:
    """Load ``path``, or the project's default config when it is None (the built-in defaults
    where the source tree's config/omr.toml is not there)."""
    if path is not None:
        return load_file(path)
    default = default_path()
    if default.is_file():
        return load_file(default)
    return from_dict({}, "<defaults>")
