"""The pure math of the paper: model, shaping, controllers, references, estimation.

Numbers in, numbers out: no clocks, buses or files, so the offline simulator,
the daemon and log replay run exactly this code. Everything here that the
real-time loop calls (``update``, ``sample``, ``ControlStep``) is plain float
arithmetic on tuples: it allocates a few tuples, never blocks and never logs.
"""
