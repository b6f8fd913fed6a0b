"""Offline work on runs: the closed-loop simulator, replay of logs, plots.

Nothing here runs on the robot's real-time path. Replay feeds a log's frames
through the daemon's own hardware component and control step, so a report and
a re-run count and compute what the daemon did.
"""
