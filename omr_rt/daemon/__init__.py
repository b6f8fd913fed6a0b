"""The control daemon: hardware component, safety monitor, one loop, lifecycle, systemd.

``hardware`` owns the link to the boards (read/write, health), ``safety``
judges the data before each control step, ``loop`` runs ticks on a clock of
:mod:`omr_rt.realtime.clocks`, ``phases`` says what each tick does,
``service`` owns the resources and the outcome, ``sdnotify`` speaks systemd's
notify protocol.
"""
