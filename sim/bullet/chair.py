"""The wheelchair body in a :class:`~sim.bullet.world.BulletWorld`: placing it, reading its pose,
commanding its two drive wheels (docs/bullet.md)."""

from __future__ import annotations

import math

import pybullet as pb

from sim.bullet import native_output_silenced
from sim.bullet.world import BulletWorld
from urdf import WHEELCHAIR_URDF

#: Geometry of urdf/wheelchair.urdf that the controllers and sensors need.
WHEEL_RADIUS = 0.16
TRACK = 0.55
#: Height of the sensor mount above the chassis origin (the drive-axle centre).
SENSOR_HEIGHT = 1.30
#: Torque limit per drive wheel (N m): a geared 24 V hub motor of a mid-wheel-drive chair.
WHEEL_TORQUE_LIMIT = 40.0
#: Tyre-floor friction of the URDF (rubber on an indoor floor).
NOMINAL_WHEEL_FRICTION = 0.9


def yaw_of(quaternion) -> float:
    x, y, z, w = quaternion
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def roll_pitch_of(quaternion) -> tuple[float, float]:
    x, y, z, w = quaternion
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch


def _rotate(quaternion, v) -> tuple[float, float, float]:
    """The vector ``v`` rotated by the unit ``quaternion`` (x, y, z, w)."""
    x, y, z, w = quaternion
    vx, vy, vz = v
    # v + 2 w (q x v) + 2 q x (q x v), q the vector part
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    ddx, ddy, ddz = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
    return vx + 2.0 * (w * cx + ddx), vy + 2.0 * (w * cy + ddy), vz + 2.0 * (w * cz + ddz)


class Chair:
    """The chair loaded from the package's URDF. Its base frame is the drive-axle centre, the
    point the chair turns about; every pose here is that frame's.

    With the profile's ``merge_fixed_links`` the seat, back, casters and sensor mount are merged
    into the chassis at load (PyBullet's ``URDF_MERGE_FIXED_LINKS``, its per-link messages
    silenced): the engine integrates 3 links instead of 10. The merged base's centre of mass is
    no longer at the axle centre (PyBullet reports the centre of mass as the base position), so
    poses are converted through the base's inertial frame. The merged base has one friction for
    all its shapes: the chassis's (PyBullet's default, 0.5), so a wall meets the same chassis as
    in the unmerged chair; the casters, frictionless ball transfers in the URDF, get it too
    (docs/bullet.md measures what that changes)."""

    def __init__(self, world: BulletWorld):
        self.world = world
        cid = world.client
        self.client = cid
        self.merged = bool(world.physics.merge_fixed_links)
        flags = pb.URDF_USE_INERTIA_FROM_FILE
        if self.merged:
            with native_output_silenced():
                self.body = pb.loadURDF(str(WHEELCHAIR_URDF), [0.0, 0.0, WHEEL_RADIUS],
                                        flags=flags | pb.URDF_MERGE_FIXED_LINKS, physicsClientId=cid)
        else:
            self.body = pb.loadURDF(str(WHEELCHAIR_URDF), [0.0, 0.0, WHEEL_RADIUS], flags=flags,
                                    physicsClientId=cid)
        names = {
            pb.getJointInfo(self.body, j, physicsClientId=cid)[1].decode(): j
            for j in range(pb.getNumJoints(self.body, physicsClientId=cid))
        }
        self.wheels = [names["left_wheel_joint"], names["right_wheel_joint"]]
        threshold = world.physics.contact_processing_threshold
        if threshold is not None:  # a contact's threshold is the smaller of its two bodies'
            for link in range(-1, pb.getNumJoints(self.body, physicsClientId=cid)):
                pb.changeDynamics(self.body, link, contactProcessingThreshold=threshold, physicsClientId=cid)
        # the base's inertial frame in its link frame: zero for the URDF's chassis, the merged
        # centre of mass otherwise
        info = pb.getDynamicsInfo(self.body, -1, physicsClientId=cid)
        if max(abs(v) for v in info[4][:3]) > 1e-9:
            raise RuntimeError("the chair's merged base has rotated principal axes; poses assume none")
        self._com = tuple(float(v) for v in info[3])
        self._forces = [WHEEL_TORQUE_LIMIT, WHEEL_TORQUE_LIMIT]
        self.wheel_friction = NOMINAL_WHEEL_FRICTION
        self.stop()

    # ------------------------------------------------------------------ state
    def place(self, x_m: float, y_m: float, yaw: float) -> None:
        """Put the chair at rest at a pose, wheels on the floor."""
        cid = self.client
        quat = pb.getQuaternionFromEuler([0.0, 0.0, yaw], physicsClientId=cid)
        ox, oy, oz = _rotate(quat, self._com)  # PyBullet places the centre of mass
        pb.resetBasePositionAndOrientation(self.body, [x_m + ox, y_m + oy, WHEEL_RADIUS + oz], quat,
                                           physicsClientId=cid)
        pb.resetBaseVelocity(self.body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=cid)
        for j in self.wheels:
            pb.resetJointState(self.body, j, 0.0, 0.0, physicsClientId=cid)
        self.stop()

    def base_state(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """Position and orientation quaternion of the base frame (the drive-axle centre)."""
        state = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        if not self.merged:  # the URDF's chassis has its centre of mass at the axle centre
            return state
        (px, py, pz), quat = state
        ox, oy, oz = _rotate(quat, self._com)
        return (px - ox, py - oy, pz - oz), quat

    def pose(self) -> tuple[float, float, float]:
        """``(x_m, y_m, yaw_rad)`` of the turning centre."""
        pos, quat = self.base_state()
        return pos[0], pos[1], yaw_of(quat)

    def sensor_pose(self) -> tuple[float, float, float]:
        """``(x_m, y_m, yaw_rad)`` of the sensor mount: over the turning centre, but 1.3 m up a
        mast (a fixed joint), so the chair's slight pitch on its casters moves it by millimetres.
        The mount's position is the base frame's plus the body's z axis times the mast height."""
        (px, py, _), (x, y, z, w) = self.base_state()
        return (px + 2.0 * (x * z + w * y) * SENSOR_HEIGHT, py + 2.0 * (y * z - w * x) * SENSOR_HEIGHT,
                yaw_of((x, y, z, w)))

    def roll_pitch(self) -> tuple[float, float]:
        return roll_pitch_of(self.base_state()[1])

    # ------------------------------------------------------------------ actuation
    def drive(self, v: float, omega: float) -> None:
        """Command a body speed ``v`` (m/s) and yaw rate ``omega`` (rad/s) as wheel velocity
        targets under the motors' torque limit."""
        half = 0.5 * TRACK * omega
        pb.setJointMotorControlArray(
            self.body, self.wheels, pb.VELOCITY_CONTROL,
            targetVelocities=[(v - half) / WHEEL_RADIUS, (v + half) / WHEEL_RADIUS],
            forces=self._forces, physicsClientId=self.client,
        )

    def stop(self) -> None:
        self.drive(0.0, 0.0)

    def set_wheel_friction(self, friction: float) -> None:
        """Tyre-floor friction of both drive wheels (the noise model's wheel slip)."""
        if friction != self.wheel_friction:
            for j in self.wheels:
                pb.changeDynamics(self.body, j, lateralFriction=friction, physicsClientId=self.client)
            self.wheel_friction = float(friction)
