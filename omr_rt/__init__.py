"""omr-rt: bounded-velocity tracking control of an omnidirectional mobile robot over CAN."""

__version__ = "0.1.0"
