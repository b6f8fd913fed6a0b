"""ODrive's flat endpoint list (``flat_endpoints.json``) and the values RxSdo/TxSdo carry.

ODrive publishes one file per firmware version and board:
``{"fw_version": "0.6.10", "hw_version": "...", "endpoints": {"axis0.config.enable_watchdog":
{"id": 154, "type": "bool", "access": "rw"}, ...}}``. The ids change between
firmware versions, so the file must be the one for the boards' firmware (the
pre-flight compares its ``fw_version`` with Get_Version's). A value travels as
its type's little-endian bytes in the frame's last four (types of up to four
bytes only). Pure but for :func:`load_endpoints`, which reads the file.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError

FORMATS = {"bool": "<?", "uint8": "<B", "int8": "<b", "uint16": "<H", "int16": "<h", "uint32": "<I",
           "int32": "<i", "float": "<f"}


@dataclass(frozen=True)
class Endpoint:
    path: str
    id: int
    type: str

    def pack(self, value) -> bytes:
        """``value`` as the RxSdo Value field's bytes."""
        fmt = FORMATS[self.type]
        return struct.pack(fmt, bool(value) if self.type == "bool" else
                           (float(value) if self.type == "float" else int(value)))

    def unpack(self, data: bytes):
        """A TxSdo Value field as the endpoint's type (bool, int or float)."""
        return struct.unpack_from(FORMATS[self.type], data)[0]


@dataclass(frozen=True)
class Endpoints:
    fw_version: str
    hw_version: str
    by_path: dict
    source: str = ""

    def __getitem__(self, path: str) -> Endpoint:
        return self.by_path[path]

    def get(self, path: str) -> Endpoint | None:
        return self.by_path.get(path)

    def __contains__(self, path: str) -> bool:
        return path in self.by_path


def parse_endpoints(data, source: str = "<endpoints>") -> Endpoints:
    """A parsed flat_endpoints.json -> Endpoints; ConfigError naming what is wrong."""
    if not isinstance(data, dict) or not isinstance(data.get("endpoints"), dict):
        raise ConfigError(f"{source}: not a flat_endpoints.json (no \"endpoints\" object)")
    for key in ("fw_version", "hw_version"):
        if not isinstance(data.get(key), str):
            raise ConfigError(f"{source}: not a flat_endpoints.json (no \"{key}\")")
    by_path = {}
    for path, entry in data["endpoints"].items():
        if not isinstance(entry, dict) or not isinstance(entry.get("id"), int):
            raise ConfigError(f"{source}: endpoint {path!r} has no integer id")
        kind = entry.get("type")
        if kind in FORMATS and 0 <= entry["id"] <= 0xFFFF:
            by_path[path] = Endpoint(path, entry["id"], kind)
        # functions, strings and 64-bit values do not fit one RxSdo: not used here
    return Endpoints(data["fw_version"], data["hw_version"], by_path, source)


def load_endpoints(path: str | Path, relative_to: str | Path | None = None) -> Endpoints:
    """Read a flat_endpoints.json (a relative path from the folder of ``relative_to``, a config file)."""
    file = Path(path)
    if not file.is_absolute() and relative_to is not None and Path(relative_to).is_file():
        file = Path(relative_to).resolve().parent / file
    try:
        data = json.loads(file.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"[boards] endpoints_json: cannot read {file}: {exc.strerror}") from exc
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"[boards] endpoints_json: {file} is not JSON: {exc}") from exc
    return parse_endpoints(data, str(file))
