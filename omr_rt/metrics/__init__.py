"""Numbers about a run: the summary keys, loop timing histograms, the run as arrays.

One code path for ``simulate --json``, ``run --json`` and ``replay --json``.
Pure: arrays and counters in, dicts out.
"""
