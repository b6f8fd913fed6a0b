"""``python -m bench [SECTION ...]``: run the sections (all by default), print one table."""

from __future__ import annotations

import importlib
import sys

SECTIONS = ("controller", "simulator", "localcan", "localcan_load", "firmware_sim_cpu", "daemon", "daemon_loaded",
            "defaults", "ticks", "commands", "live", "log_size", "replay", "identification")


def _cell(x) -> str:
    return "-" if x is None else (f"{x:.3g}" if isinstance(x, float) else str(x))


def table(rows) -> str:
    header = ("figure", "ours (median)", "baseline (median)", "ours/baseline", "baseline", "target")
    lines = [header]
    for row in rows:
        ratio = f"{row.value / row.baseline:.2f}" if row.baseline and row.value else "-"
        lines.append((row.figure, _cell(row.value), _cell(row.baseline), ratio, row.baseline_name, row.target))
    widths = [max(len(line[i]) for line in lines) for i in range(len(header))]
    out = []
    for n, line in enumerate(lines):
        out.append("  ".join(cell.ljust(w) for cell, w in zip(line, widths)).rstrip())
        if n == 0:
            out.append("  ".join("-" * w for w in widths))
    return "\n".join(out)


def main(names) -> int:
    unknown = [name for name in names if name not in SECTIONS]
    if unknown:
        print(f"bench: unknown section {unknown[0]!r} (known: {', '.join(SECTIONS)})", file=sys.stderr)
        return 2
    rows = []
    for name in names or SECTIONS:
        print(f"... {name}", file=sys.stderr, flush=True)
        rows.extend(importlib.import_module(f"bench.{name}").rows())
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
