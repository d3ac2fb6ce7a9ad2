"""The three grid actions as closed-loop controllers on the drive wheels (docs/bullet.md).

``forward`` drives to the centre of the next cell along the heading, ``left``/``right`` turn in
place by 45 degrees. Both control the body speed and yaw rate from the pose at 60 Hz, within the
acceleration and speed limits of a powered chair, and command the wheels as velocity targets
under the motors' torque limit. A primitive ends when the chair is at (almost) rest within the
stopping band of the world's physics profile (:mod:`sim.bullet.physics`), or at its time-out.
Whether a primitive runs at all (actuator fault, refusal) is decided by the caller
(:class:`sim.bullet.twin.BulletTwin`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.bullet.chair import Chair, yaw_of
from sim.bullet.world import BulletWorld


@dataclass(frozen=True)
class MotionLimits:
    """Limits of a powered chair in its indoor drive profile (docs/bullet.md cites them)."""

    max_speed: float = 1.2  # m/s (4.3 km/h; outdoor profiles reach 6-10 km/h)
    max_accel: float = 1.0  # m/s^2, for a seated rider's comfort
    max_yaw_rate: float = 1.5  # rad/s (86 deg/s)
    max_yaw_accel: float = 3.0  # rad/s^2


@dataclass(frozen=True)
class StopTolerance:
    """Where a primitive may stop: the controller's own stopping band is the physics profile's
    (1 cm and 0.5 degree for ``accurate``, 2 cm and 1.5 degrees for ``fast``); the documented
    guarantee after any primitive, in every profile, is this looser band (it includes settling)."""

    position: float = 0.03  # m from the cell centre
    heading: float = math.radians(2.0)  # rad from k * pi/4


#: A primitive gives up after this long (s): about 3x the nominal duration.
FORWARD_TIMEOUT = 8.0
TURN_TIMEOUT = 4.0
#: A drive that gains less than STALL_DISTANCE toward its target in STALL_TIME is stuck (it
#: pushes against something its sensing missed) and gives up before its time-out.
STALL_TIME = 1.0
STALL_DISTANCE = 0.01

# Controller gains; see the docs for the closed loop they make.
_K_ALONG = 6.0  # 1/s, speed per metre of remaining distance near the target
_K_YAW = 4.0  # 1/s, yaw rate per radian of heading error
_K_CROSS = 4.0  # 1/m^2 (x speed), yaw rate per metre of cross-track error
_K_HOLD = 2.0  # 1/s, position hold while turning
_BRAKE_SHARE = 0.8  # braking profile uses 80% of the limit, so the ramped command can follow it


def wrap(angle: float) -> float:
    """An angle in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _ramp(current: float, target: float, step: float) -> float:
    if target > current + step:
        return current + step
    if target < current - step:
        return current - step
    return target


def _profile(error: float, limit: float, accel: float, gain: float) -> float:
    """Signed speed toward zero error: the braking curve sqrt(2 a |e|), capped by the speed
    limit, linear (gain * e) close to the target so the loop does not chatter."""
    mag = abs(error)
    speed = min(limit, math.sqrt(2.0 * _BRAKE_SHARE * accel * mag), gain * mag)
    return speed if error >= 0 else -speed


@dataclass
class MotionResult:
    """What one controller run did."""

    reached: bool
    sim_time: float
    periods: int
    max_tilt: float  # largest tilt from upright seen in the loop (rad): bounds |roll|, |pitch|


class MotionController:
    """Drives ``chair`` in ``world`` to poses; the ramped speed commands are its only memory."""

    def __init__(self, world: BulletWorld, chair: Chair, limits: MotionLimits | None = None):
        self.world = world
        self.chair = chair
        self.limits = limits if limits is not None else MotionLimits()

    def drive_to(self, x: float, y: float, yaw: float, timeout: float = FORWARD_TIMEOUT) -> MotionResult:
        """Drive along the line through ``(x, y)`` with direction ``yaw`` and stop at ``(x, y)``
        facing ``yaw`` (forwards or backwards: the sign of the remaining distance decides).
        Gives up (``reached`` False) at the time-out or when stuck."""
        return self._run(x, y, yaw, translate=True, timeout=timeout)

    def return_to(self, x: float, y: float, yaw: float) -> MotionResult:
        """Recover a pose from anywhere near it: turn toward ``(x, y)`` (or away, to back up if
        that is the smaller turn), drive there, turn to ``yaw``. Used after a failed forward,
        whose end pose may be off its line (a collision turns the chair)."""
        px, py, heading = self.chair.pose()
        results = []
        if math.hypot(x - px, y - py) > self.world.physics.stop_distance:
            bearing = math.atan2(y - py, x - px)
            if abs(wrap(bearing - heading)) > math.pi / 2:
                bearing = wrap(bearing + math.pi)  # back up: the smaller turn
            results.append(self.turn_to(px, py, bearing))
            results.append(self.drive_to(x, y, bearing))
        results.append(self.turn_to(x, y, yaw))
        return MotionResult(
            all(r.reached for r in results), sum(r.sim_time for r in results),
            sum(r.periods for r in results), max(r.max_tilt for r in results),
        )

    def turn_to(self, x: float, y: float, yaw: float, timeout: float = TURN_TIMEOUT) -> MotionResult:
        """Turn in place to ``yaw`` while holding the turning centre at ``(x, y)``."""
        return self._run(x, y, yaw, translate=False, timeout=timeout)

    def _run(self, tx: float, ty: float, target_yaw: float, translate: bool, timeout: float) -> MotionResult:
        lim, chair, world = self.limits, self.chair, self.world
        phys = world.physics
        done_distance, done_yaw, done_speed = phys.stop_distance, phys.stop_heading, phys.stop_speed
        dt = world.control_period
        dv, dw = lim.max_accel * dt, lim.max_yaw_accel * dt
        ux, uy = math.cos(target_yaw), math.sin(target_yaw)
        v = omega = 0.0
        sent = (0.0, 0.0)  # the wheel command in force: every primitive ends with stop()
        max_periods = int(math.ceil(timeout / dt))
        reached = False
        periods = 0
        max_q = 0.0  # largest qx^2 + qy^2 of the orientation quaternion
        stall_periods = max(1, int(round(STALL_TIME / dt)))
        best, best_at = math.inf, 0  # the smallest remaining distance so far, and when
        read, drive, step = chair.base_state, chair.drive, world.step  # the loop's calls, bound once
        while periods < max_periods:
            pos, quat = read()
            yaw = yaw_of(quat)
            q = quat[0] * quat[0] + quat[1] * quat[1]
            if q > max_q:
                max_q = q
            ex, ey = tx - pos[0], ty - pos[1]
            yaw_err = wrap(target_yaw - yaw)
            if translate:
                along = ex * ux + ey * uy
                cross = ux * ey - uy * ex
                if (abs(along) < done_distance and abs(yaw_err) < done_yaw
                        and abs(v) < done_speed and abs(omega) < done_speed):
                    reached = True
                    break
                remaining = math.hypot(ex, ey)
                if remaining < best - STALL_DISTANCE:
                    best, best_at = remaining, periods
                elif periods - best_at > stall_periods and remaining > 5 * STALL_DISTANCE:
                    break  # stuck short of the target (the final settling may be slow: fine)
                v_target = _profile(along, lim.max_speed, lim.max_accel, _K_ALONG)
                # heading hold plus cross-track steering (sign-correct backwards too)
                w_target = _K_YAW * yaw_err + _K_CROSS * v * cross
                w_target = max(-lim.max_yaw_rate, min(lim.max_yaw_rate, w_target))
            else:
                if abs(yaw_err) < done_yaw and abs(omega) < done_speed:
                    reached = True
                    break
                along = ex * math.cos(yaw) + ey * math.sin(yaw)
                v_target = max(-0.1, min(0.1, _K_HOLD * along))
                w_target = _profile(yaw_err, lim.max_yaw_rate, lim.max_yaw_accel, _K_ALONG)
            v = _ramp(v, v_target, dv)
            omega = _ramp(omega, w_target, dw)
            if v != sent[0] or omega != sent[1]:  # an unchanged command need not be sent again
                drive(v, omega)
                sent = (v, omega)
            step()
            periods += 1
        chair.stop()
        for _ in range(phys.settle_periods):
            world.step()
        periods += phys.settle_periods
        # the angle between the body's and the world's vertical: it bounds |roll| and |pitch|
        max_tilt = 2.0 * math.asin(min(1.0, math.sqrt(max_q)))
        return MotionResult(reached, periods * dt, periods, max_tilt)
