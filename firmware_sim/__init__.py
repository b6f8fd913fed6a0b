"""Simulated ODrive motor boards (CANSimple 0.6.x) driving the OMR of the paper.

``firmware-sim`` / ``python -m firmware_sim``: three axes on one bus, the robot
dynamics as their load, in real time or in lockstep with the host.
"""
