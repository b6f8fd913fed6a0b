"""One error tree for the whole package.

Every error a user can cause or meet derives from :class:`OmrError`; the
command line prints ``omr-rt: error: <message>`` for these and exits non-zero
(``--debug`` shows the traceback). Causes are chained with ``raise ... from``.
"""


class OmrError(Exception):
    """Root of all omr-rt errors. ``exit_code`` is what the CLI exits with."""

    exit_code = 1


class ConfigError(OmrError):
    """A configuration file or command-line value is invalid (exit code 2)."""

    exit_code = 2


class TrajectoryError(ConfigError):
    """A reference trajectory violates a precondition, e.g. condition (14)."""


class ProtocolError(OmrError):
    """A CAN frame cannot be decoded as the CANSimple message it claims to be."""


class BusError(OmrError):
    """The CAN bus could not be opened, or failed while in use."""


class ControlFault(OmrError):
    """The daemon detected an unsafe condition and stopped the robot."""


class LogError(OmrError):
    """An MCAP log could not be written or read."""


class IdentificationError(OmrError):
    """A log cannot identify the model: unreadable, cut short, without the data the fit needs, or
    not exciting a parameter (exit code 2, bad input)."""

    exit_code = 2
