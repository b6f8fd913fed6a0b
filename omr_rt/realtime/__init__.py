"""Real time on Linux: process set-up (SCHED_FIFO, affinity, mlockall, timer slack)
and the tick clocks a loop runs on (fixed period, lockstep).

The daemon's loop and firmware-sim's loop are the same shape, ``wait`` ->
work -> ``advance``, on one of these clocks (after ros2_control's sleeping
policies). Standard library only.
"""
