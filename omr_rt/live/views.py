"""What Foxglove's own panels draw without configuration, made from the log's messages.

From each state message (``/omr/state``: q and q_d [m, m, rad]): the frames
``odom`` -> ``base_link`` (the estimated pose) and ``odom`` -> ``reference``
(q_d) on ``/tf`` (``foxglove.FrameTransforms``, the 3D panel), the two poses
as ``foxglove.PoseInFrame`` and their recent paths as
``foxglove.PosesInFrame`` (a pose every :data:`PATH_PERIOD_S`, the last
``path_length``), and the bounds in force on ``/omr/bounds`` (JSON: ``lower``,
``upper`` [m/s, m/s, rad/s], for the plots of qdot; they follow a
``parameters`` event's new values). From each event (``/omr/events``): a
``foxglove.Log`` on ``/omr/log`` (the Log panel). The views are made at most ``rate_hz`` times a
second: they are for eyes, the log keeps every step.
"""

from __future__ import annotations

import collections
import json
import math

import orjson
from foxglove import Channel

from foxglove.channels import FrameTransformsChannel, LogChannel, PoseInFrameChannel, PosesInFrameChannel
from foxglove.messages import (FrameTransform, FrameTransforms, Log, LogLevel, Pose, PoseInFrame, PosesInFrame,
                               Quaternion, Timestamp, Vector3)

TF_TOPIC, POSE_TOPIC, REFERENCE_POSE_TOPIC = "/tf", "/omr/pose", "/omr/reference_pose"
PATH_TOPIC, REFERENCE_PATH_TOPIC, LOG_TOPIC = "/omr/path", "/omr/reference_path", "/omr/log"
BOUNDS_TOPIC = "/omr/bounds"
VIEW_TOPICS = (TF_TOPIC, POSE_TOPIC, REFERENCE_POSE_TOPIC, PATH_TOPIC, REFERENCE_PATH_TOPIC, LOG_TOPIC, BOUNDS_TOPIC)
_VEC3 = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
BOUNDS_SCHEMA = {"title": "omr_rt.Bounds", "description": "The velocity bounds in force [m/s, m/s, rad/s].",
                 "type": "object", "properties": {"lower": _VEC3, "upper": _VEC3}}
WORLD, ROBOT, REFERENCE = "odom", "base_link", "reference"
PATH_PERIOD_S = 0.1
LEVELS = {"info": LogLevel.Info, "warning": LogLevel.Warning, "fault": LogLevel.Error}


def stamp(log_time_ns: int) -> Timestamp:
    return Timestamp(sec=log_time_ns // 1_000_000_000, nsec=log_time_ns % 1_000_000_000)


def heading(phi: float) -> Quaternion:
    """A turn of ``phi`` [rad] about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * phi), w=math.cos(0.5 * phi))


def pose(q) -> Pose:
    """x, y [m], phi [rad] as a 3D pose on the floor (z = 0, a turn about z)."""
    return Pose(position=Vector3(x=q[0], y=q[1], z=0.0), orientation=heading(q[2]))


def transform(log_time_ns: int, child: str, q) -> FrameTransform:
    return FrameTransform(timestamp=stamp(log_time_ns), parent_frame_id=WORLD, child_frame_id=child,
                          translation=Vector3(x=q[0], y=q[1], z=0.0), rotation=heading(q[2]))


class Views:
    """The view channels, and what they were last given."""

    def __init__(self, rate_hz: float, path_length: int, lower=(0.0, 0.0, 0.0), upper=(0.0, 0.0, 0.0)):
        self.period_ns = int(1e9 / rate_hz)
        self.bounds = {"lower": list(lower), "upper": list(upper)}
        self.bounds_channel = Channel(BOUNDS_TOPIC, schema=BOUNDS_SCHEMA)
        self.tf = FrameTransformsChannel(TF_TOPIC)
        self.pose, self.reference_pose = PoseInFrameChannel(POSE_TOPIC), PoseInFrameChannel(REFERENCE_POSE_TOPIC)
        self.path, self.reference_path = PosesInFrameChannel(PATH_TOPIC), PosesInFrameChannel(REFERENCE_PATH_TOPIC)
        self.log = LogChannel(LOG_TOPIC)
        self.trail = collections.deque(maxlen=path_length)
        self.reference_trail = collections.deque(maxlen=path_length)
        self.last_ns = -(1 << 62)
        self.last_path_ns = -(1 << 62)

    def due(self, log_time_ns: int) -> bool:
        """Whether a state message at ``log_time_ns`` makes the views (at most rate_hz a second)."""
        return log_time_ns - self.last_ns >= self.period_ns

    def state(self, log_time_ns: int, message: dict) -> None:
        """A state message that is :meth:`due`: the poses and, every PATH_PERIOD_S, the paths."""
        self.last_ns = log_time_ns
        q, q_d = message["q"], message["q_d"]
        if self.tf.has_sinks():
            self.tf.log(FrameTransforms(transforms=[transform(log_time_ns, ROBOT, q),
                                                    transform(log_time_ns, REFERENCE, q_d)]), log_time=log_time_ns)
        for channel, values in ((self.pose, q), (self.reference_pose, q_d)):
            if channel.has_sinks():
                channel.log(PoseInFrame(timestamp=stamp(log_time_ns), frame_id=WORLD, pose=pose(values)),
                            log_time=log_time_ns)
        if self.bounds_channel.has_sinks():
            self.bounds_channel.log(orjson.dumps(self.bounds), log_time=log_time_ns)
        if log_time_ns - self.last_path_ns >= PATH_PERIOD_S * 1e9:
            self.last_path_ns = log_time_ns
            self.trail.append(pose(q))
            self.reference_trail.append(pose(q_d))
            for channel, trail in ((self.path, self.trail), (self.reference_path, self.reference_trail)):
                if channel.has_sinks():
                    channel.log(PosesInFrame(timestamp=stamp(log_time_ns), frame_id=WORLD, poses=list(trail)),
                                log_time=log_time_ns)

    def event(self, log_time_ns: int, message: dict) -> None:
        """An event (every one) as a Log line: "event: detail"; new bounds from a parameters event."""
        if message["event"] == "parameters":
            try:
                changed = json.loads(message["detail"])
                for key, name in (("lower_bounds", "lower"), ("upper_bounds", "upper")):
                    if key in changed:
                        self.bounds[name] = list(changed[key]["new"])
            except (ValueError, KeyError, TypeError):
                pass  # not ours to judge: the Log line below still shows it
        if self.log.has_sinks():
            text = f"{message['event']}: {message['detail']}" if message.get("detail") else message["event"]
            self.log.log(Log(timestamp=stamp(log_time_ns), level=LEVELS.get(message["level"], LogLevel.Unknown),
                             message=text, name="omr-rt"), log_time=log_time_ns)

    def restart(self) -> None:
        """Forget the paths and the decimation (a seek in playback)."""
        self.trail.clear()
        self.reference_trail.clear()
        self.last_ns = self.last_path_ns = -(1 << 62)
