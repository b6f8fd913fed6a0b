"""Configuration: TOML files -> frozen dataclasses, checked once at load.

``schema`` holds the sections and the choices they allow, ``loader`` reads
TOML (only ``load_file`` touches the file system), ``checks`` holds the rules
across fields. The names most callers need are re-exported here.
"""

from .checks import budget_of, validate
from .loader import MOVED, default_path, from_dict, load, load_file, load_string, load_waypoints
from .schema import (AXES, BoardsConfig, CanConfig, Config, ControllerConfig, DaemonConfig, FirmwareSimConfig,
                     LoggingConfig, PlantOverrides, RobotConfig, SafetyConfig, SimulationConfig,
                     TrajectoryConfig)

__all__ = ["AXES", "MOVED", "BoardsConfig", "CanConfig", "Config", "ControllerConfig", "DaemonConfig",
           "FirmwareSimConfig", "LoggingConfig", "PlantOverrides", "RobotConfig", "SafetyConfig", "SimulationConfig",
           "TrajectoryConfig", "budget_of", "default_path", "from_dict", "load", "load_file", "load_string",
           "load_waypoints", "validate"]
