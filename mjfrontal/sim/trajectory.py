"""Reference trajectories on the orbit sphere, as (position, velocity, acceleration, heading) in the world.

Both references move the spherical coordinates (elevation e, world azimuth a, radius r) and map them, with
their first two time derivatives, to Cartesian ones, so the drone is asked to fly along the sphere, never along
a chord. The heading keeps the drone's nose towards the head.
"""
from __future__ import annotations

import math

from ..data.grid import PAN_RANGE, TILT_RANGE


def sphere_reference(center, e, a, r, de, da, dr, dde, dda, ddr):
    """Cartesian reference (rx, ry, rz, vx, vy, vz, ax, ay, az, hx, hy) of a point moving in (e, a, r)."""
    ce, se, ca, sa = math.cos(e), math.sin(e), math.cos(a), math.sin(a)
    # d: unit direction; d_e, d_a: its partial derivatives; second derivatives d_ee = -d, d_ea, d_aa.
    dx, dy, dz = ce * ca, ce * sa, se
    dex, dey, dez = -se * ca, -se * sa, ce
    dax, day = -ce * sa, ce * ca
    vx = r * (dex * de + dax * da) + dr * dx
    vy = r * (dey * de + day * da) + dr * dy
    vz = r * dez * de + dr * dz
    de2, da2, deda = de * de, da * da, 2.0 * de * da
    ax = (r * (-dx * de2 + se * sa * deda - dx * da2 + dex * dde + dax * dda)
          + 2.0 * dr * (dex * de + dax * da) + ddr * dx)
    ay = (r * (-dy * de2 - se * ca * deda - dy * da2 + dey * dde + day * dda)
          + 2.0 * dr * (dey * de + day * da) + ddr * dy)
    az = r * (-dz * de2 + dez * dde) + 2.0 * dr * dez * de + ddr * dz
    return (center[0] + r * dx, center[1] + r * dy, center[2] + r * dz, vx, vy, vz, ax, ay, az, -ca, -sa)


class SphereMove:
    """Rest-to-rest move in (tilt, pan, radius) from a start to a target along a degree-7 polynomial.

    The degree-7 profile starts and ends with zero velocity, acceleration and jerk: a quadrotor's body rate
    follows the jerk of its path, so a profile with a jerk step (like the quintic) would ask for an instant
    jump in body rate. The path is straight in (tilt, pan) and so lies on the sphere, the radius blending from
    the start's actual radius to the nominal one. The duration is the shortest that keeps the path's peak
    acceleration, snap (which sets the angular acceleration) and speed within ``max_acc``, ``max_snap`` and
    ``max_speed``, its vertical acceleration within ``max_fall_acc`` (accelerating downwards at nearly g
    leaves the rotors no thrust to steer with), and at least ``min_time`` unless there is nothing to fly.
    """

    # Peaks over u in [0, 1] of the profile s(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7 and its derivatives:
    # speed (at u = 1/2), acceleration, and snap (at both ends).
    PEAK_SPEED, PEAK_ACC, PEAK_SNAP = 2.1875, 7.5132, 840.0

    def __init__(self, center, head_yaw: float, start, target, radius: float,
                 max_acc: float, max_fall_acc: float, max_snap: float, max_speed: float, min_time: float):
        (t0, p0, r0), (t1, p1) = start, target
        self.center = center
        self.e0, self.a0, self.r0 = math.radians(-t0), math.radians(p0 + head_yaw), r0
        self.de = math.radians(-(t1 - t0))
        self.da = math.radians(p1 - p0)
        self.dr = radius - r0
        e_mid = self.e0 + 0.5 * self.de
        length = math.sqrt((radius * self.de) ** 2 + (radius * math.cos(e_mid) * self.da) ** 2 + self.dr ** 2)
        rise = abs((r0 + self.dr) * math.sin(self.e0 + self.de) - r0 * math.sin(self.e0))
        if length < 1e-9:
            self.duration = 0.0
        else:
            self.duration = max(min_time, math.sqrt(self.PEAK_ACC * length / max_acc),
                                math.sqrt(self.PEAK_ACC * rise / max_fall_acc),
                                (self.PEAK_SNAP * length / max_snap) ** 0.25,
                                self.PEAK_SPEED * length / max_speed)

    def __call__(self, t: float):
        T = self.duration
        if t >= T:
            s, sd, sdd = 1.0, 0.0, 0.0
        else:
            u = t / T
            u2 = u * u
            v = 1.0 - u
            s = u2 * u2 * (35.0 - 84.0 * u + 70.0 * u2 - 20.0 * u2 * u)
            sd = 140.0 * u2 * u * v * v * v / T
            sdd = 420.0 * u2 * v * v * (1.0 - 2.0 * u) / (T * T)
        de, da, dr = self.de, self.da, self.dr
        return sphere_reference(self.center, self.e0 + de * s, self.a0 + da * s, self.r0 + dr * s,
                                de * sd, da * sd, dr * sd, de * sdd, da * sdd, dr * sdd)


class _RateAxis:
    """One angle driven by a commanded rate, with bounded acceleration and jerk, stopping at its bounds.

    The acceleration slews (at most ``jerk``) towards K (command - rate), capped at ``acc``, with
    K = jerk / acc so the rate settles without overshoot. Near a bound the command is cut to the fastest rate
    from which the drone can still stop in the room left, and the angle is held at the bound if it still
    gets there (then at a rate below 1 deg/s).
    """

    def __init__(self, lo: float, hi: float, acc: float, jerk: float, dt: float):
        self.lo, self.hi, self.acc, self.jerk_step, self.dt = lo, hi, acc, jerk * dt, dt
        self.gain = jerk / acc
        self.hold(0.0)

    def hold(self, angle: float) -> None:
        self.angle, self.rate, self.accel = angle, 0.0, 0.0

    def _stoppable(self, room: float) -> float:
        # Ramp-down at acc, then a linear tail (rate = k * room) slow enough (k well below the rate loop's
        # gain) that the jerk-limited rate loop follows it without overshooting the bound.
        a, k = self.acc, 0.35 * self.gain
        return a * (math.sqrt(1.0 / (k * k) + 2.0 * room / a) - 1.0 / k)

    def step(self, command: float) -> None:
        if command > 0.0:
            command = min(command, self._stoppable(max(0.0, self.hi - self.angle)))
        elif command < 0.0:
            command = max(command, -self._stoppable(max(0.0, self.angle - self.lo)))
        target = self.gain * (command - self.rate)
        target = max(-self.acc, min(self.acc, target))
        js = self.jerk_step
        accel = self.accel + max(-js, min(js, target - self.accel))
        dt = self.dt
        angle = self.angle + (self.rate + 0.5 * accel * dt) * dt
        rate = self.rate + accel * dt
        if angle >= self.hi or angle <= self.lo:
            angle, rate, accel = min(self.hi, max(self.lo, angle)), 0.0, 0.0
        self.angle, self.rate, self.accel = angle, rate, accel


class RateReference:
    """Reference for commanded tilt/pan rates (deg/s), smooth and kept within the tilt/pan bounds.

    Each angle follows its commanded rate with at most ``acc`` (deg/s^2) of angular acceleration and
    ``jerk`` (deg/s^3) of its change, so the drone's attitude never has to jump. It keeps its state between
    calls, so consecutive decision periods join smoothly; ``hold()`` restarts it at rest at a pose.
    """

    def __init__(self, center, head_yaw: float, radius: float, acc: float, jerk: float, dt: float):
        self.center, self.yaw, self.radius = center, head_yaw, radius
        self.tilt_axis = _RateAxis(TILT_RANGE[0], TILT_RANGE[1], acc, jerk, dt)
        self.pan_axis = _RateAxis(PAN_RANGE[0], PAN_RANGE[1], acc, jerk, dt)

    def hold(self, tilt: float, pan: float) -> None:
        self.tilt_axis.hold(tilt)
        self.pan_axis.hold(pan)

    @property
    def tilt(self) -> float:
        return self.tilt_axis.angle

    @property
    def pan(self) -> float:
        return self.pan_axis.angle

    def step(self, tilt_cmd: float, pan_cmd: float):
        """Advance one tick towards the commanded rates; returns the reference at the new time."""
        self.tilt_axis.step(tilt_cmd)
        self.pan_axis.step(pan_cmd)
        return self.current()

    def current(self):
        """The Cartesian reference (see sphere_reference) at the current time."""
        k = math.pi / 180.0
        t, p = self.tilt_axis, self.pan_axis
        return sphere_reference(self.center, -t.angle * k, (p.angle + self.yaw) * k, self.radius,
                                -t.rate * k, p.rate * k, 0.0, -t.accel * k, p.accel * k, 0.0)
