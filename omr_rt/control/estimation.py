"""Body velocity and pose from wheel encoders: wheel kinematics, pure.

qdot = B(phi)^-T thetadot (the rolling constraint of eq. (2) inverted) and
odometry dq = B(phi_mid)^-T dtheta from wheel angle increments, with phi at
the middle of the increment. Real-time safe: floats and tuples only.
"""

from __future__ import annotations

from .model import RobotModel, Vec3, rotate


class WheelOdometry:
    def __init__(self, model: RobotModel, initial_pose: Vec3 = (0.0, 0.0, 0.0)):
        self.model = model
        self.pose: Vec3 = tuple(initial_pose)  # type: ignore[assignment]
        self.velocity: Vec3 = (0.0, 0.0, 0.0)
        self._last_angles: Vec3 | None = None

    def update(self, wheel_angles: Vec3, wheel_speeds: Vec3) -> tuple[Vec3, Vec3]:
        """New wheel angles [rad] and speeds [rad/s] -> (pose q, velocity qdot)."""
        model = self.model
        if self._last_angles is not None:
            last = self._last_angles
            increment = (wheel_angles[0] - last[0], wheel_angles[1] - last[1], wheel_angles[2] - last[2])
            p = self.pose
            # the increment in the robot's frame; its heading change does not depend on the heading,
            # and the translation is taken at the mid heading
            body = model.body_frame_velocity(increment)
            dx, dy, dp = rotate(p[2] + 0.5 * body[2], body)
            self.pose = (p[0] + dx, p[1] + dy, p[2] + dp)
        self._last_angles = wheel_angles
        self.velocity = model.body_velocity(self.pose[2], wheel_speeds)
        return self.pose, self.velocity
