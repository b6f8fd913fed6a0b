"""Model identification from logs: eqs. (1)-(2) with wheel friction fitted by linear least squares.

``logdata`` reads a log (the I/O edge); the rest is pure, numbers in and
numbers out: ``regressor`` (the equations, linear in the parameters),
``filtering`` (parallel low-pass and decimation), ``leastsquares`` (the fit,
its intervals, the refusal of unexcited parameters), ``identify`` (runs to a
fit), ``output`` (JSON, table, [robot] TOML) and ``plot``.
"""
