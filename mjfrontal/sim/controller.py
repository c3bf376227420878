"""Cascaded quadrotor controller: position -> attitude -> body moments -> four rotor thrusts.

A geometric controller on SE(3) (Lee, Leok & McClamroch, CDC 2010): the position loop asks for a force, whose
direction is the desired thrust axis and whose projection on the current thrust axis is the collective
thrust; the attitude loop turns the body towards that axis (and the reference yaw) with a PD law on SO(3);
the mixer inverts the rotor geometry. Everything is scalar float math on purpose: it runs once per control
tick, and small numpy calls would cost more than the arithmetic.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from .params import ControllerGains


class ThrustMixer:
    """Maps (collective thrust, body moments) to the thrusts of four rotors pushing along body z.

    Rotor i at body position (x_i, y_i) with thrust f_i gives moment (y_i f_i, -x_i f_i, k_i f_i), k_i being
    its reaction torque per newton (the sign is the spin direction).
    """

    def __init__(self, rotor_xy, yaw_coef, thrust_max: float):
        rows = [[1.0] * 4, [y for _, y in rotor_xy], [-x for x, _ in rotor_xy], list(yaw_coef)]
        a = np.array(rows, dtype=float)
        if a.shape != (4, 4) or abs(np.linalg.det(a)) < 1e-9:
            raise ValueError(f"rotor layout {rotor_xy} / yaw coefficients {yaw_coef} cannot be mixed")
        inverse = np.linalg.inv(a)
        self.inverse = tuple(tuple(float(v) for v in row) for row in inverse)
        self._flat = tuple(float(v) for v in inverse.ravel())
        self._yaw_gain = float(np.abs(inverse[:, 3]).max())
        self.thrust_max = float(thrust_max)

    def __call__(self, thrust: float, mx: float, my: float, mz: float) -> tuple[float, float, float, float]:
        """Rotor thrusts within [0, thrust_max], by priority: roll and pitch first (they steer the thrust), then
        the collective thrust (shifted as a whole where a rotor would leave its range), and yaw last, cut to
        the margin the rotors have left (its authority is a small reaction torque per newton)."""
        a0, b0, c0, d0, a1, b1, c1, d1, a2, b2, c2, d2, a3, b3, c3, d3 = self._flat
        top = self.thrust_max
        f0 = a0 * thrust + b0 * mx + c0 * my
        f1 = a1 * thrust + b1 * mx + c1 * my
        f2 = a2 * thrust + b2 * mx + c2 * my
        f3 = a3 * thrust + b3 * mx + c3 * my
        lo, hi = min(f0, f1, f2, f3), max(f0, f1, f2, f3)
        if hi - lo > top:  # roll/pitch alone exceed the range: scale them down around the middle
            k = top / (hi - lo)
            s = 0.5 * top - k * 0.5 * (lo + hi)
            f0, f1, f2, f3 = s + k * f0, s + k * f1, s + k * f2, s + k * f3
        elif lo < 0.0:
            f0, f1, f2, f3 = f0 - lo, f1 - lo, f2 - lo, f3 - lo
        elif hi > top:
            s = hi - top
            f0, f1, f2, f3 = f0 - s, f1 - s, f2 - s, f3 - s
        room = min(f0, f1, f2, f3, top - f0, top - f1, top - f2, top - f3) / self._yaw_gain
        mz = room if mz > room else -room if mz < -room else mz
        f0, f1, f2, f3 = f0 + d0 * mz, f1 + d1 * mz, f2 + d2 * mz, f3 + d3 * mz
        return (0.0 if f0 < 0.0 else top if f0 > top else f0, 0.0 if f1 < 0.0 else top if f1 > top else f1,
                0.0 if f2 < 0.0 else top if f2 > top else f2, 0.0 if f3 < 0.0 else top if f3 > top else f3)


def _attitude(fx, fy, fz, cx, cy):
    """Rotation whose z axis is along the force f and whose x axis is as close to the heading (cx, cy, 0) as
    that allows, as its columns (b1, b2, b3) flattened."""
    n = math.sqrt(fx * fx + fy * fy + fz * fz)
    b3x, b3y, b3z = fx / n, fy / n, fz / n
    b2x, b2y, b2z = -b3z * cy, b3z * cx, b3x * cy - b3y * cx  # b3 x (cx, cy, 0)
    n = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
    b2x, b2y, b2z = b2x / n, b2y / n, b2z / n
    return (b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x, b2x, b2y, b2z, b3x, b3y, b3z)


class GeometricController:
    """Turns the drone state and a reference into rotor thrusts.

    State: world position p, world velocity v, orientation quaternion q (w, x, y, z; body to world) and
    body-frame angular velocity w, as MuJoCo's free joint stores them. A reference is a tuple (position,
    velocity, acceleration, heading): 3 + 3 + 3 world values and a horizontal unit vector (cx, cy) for the
    body's x axis. The controller takes the reference now and one control period ahead: the change of the
    attitude that the reference alone asks for (its acceleration against gravity) between the two gives the
    feed-forward body rate, and its change between ticks the feed-forward angular acceleration. Call
    ``reset()`` when the reference jumps (a new placement).
    """

    def __init__(self, mass: float, inertia, mixer: ThrustMixer, dt: float, gravity: float = 9.81,
                 gains: ControllerGains | None = None):
        g = gains or ControllerGains()
        self.mass, self.gravity, self.dt = float(mass), float(gravity), float(dt)
        self.jx, self.jy, self.jz = (float(v) for v in inertia)
        self.kp, self.kv = g.pos_freq ** 2, 2.0 * g.pos_damping * g.pos_freq  # per unit mass
        self.kr = (self.jx * g.att_freq ** 2, self.jy * g.att_freq ** 2, self.jz * g.yaw_freq ** 2)
        self.kw = (2 * g.att_damping * g.att_freq * self.jx, 2 * g.att_damping * g.att_freq * self.jy,
                   2 * g.yaw_damping * g.yaw_freq * self.jz)
        self.mixer = mixer
        self.reset()

    @classmethod
    def for_model(cls, model: mujoco.MjModel, body: int, actuators, dt: float,
                  gains: ControllerGains | None = None) -> GeometricController:
        """Build from the compiled model: mass, inertia, rotor sites, yaw coefficients and thrust limit."""
        rotor_xy, yaw_coef = [], []
        for a in actuators:
            if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_SITE:
                raise ValueError(f"actuator {a} is not a site (rotor) actuator")
            site = model.actuator_trnid[a, 0]
            if model.site_bodyid[site] != body or np.any(model.site_quat[site] != (1, 0, 0, 0)):
                raise ValueError(f"rotor site {site} must sit on the drone body, aligned with it")
            gear = model.actuator_gear[a]
            if np.any(gear[[0, 1, 3, 4]] != 0) or gear[2] != 1:
                raise ValueError(f"rotor actuator {a} gear must be (0, 0, 1, 0, 0, k), got {gear}")
            rotor_xy.append((float(model.site_pos[site, 0]), float(model.site_pos[site, 1])))
            yaw_coef.append(float(gear[5]))
        top = float(min(model.actuator_ctrlrange[a, 1] for a in actuators))
        mixer = ThrustMixer(rotor_xy, yaw_coef, top)
        if np.any(model.body_ipos[body] != 0) or np.any(model.body_iquat[body] != (1, 0, 0, 0)):
            raise ValueError("the drone's inertial frame must be its body frame")
        gravity = -float(model.opt.gravity[2])
        return cls(float(model.body_mass[body]), model.body_inertia[body], mixer, dt, gravity, gains)

    def reset(self) -> None:
        self._next_ref = self._next_att = None  # the last "ahead" reference and its attitude
        self._rate_ff = (0.0, 0.0, 0.0)
        # Constants unpacked once per call (attribute lookups cost more than the arithmetic here).
        self._k = (self.kp, self.kv, self.mass, self.gravity, self.jx, self.jy, self.jz, *self.kr, *self.kw,
                   0.5 / self.dt, 1.0 / self.dt)

    def __call__(self, px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz, ref, ref_next):
        kp, kv, m, g, jx, jy, jz, kr0, kr1, kr2, kw0, kw1, kw2, half_rate, rate = self._k
        # Body-to-world rotation R from the quaternion.
        r00 = 1 - 2 * (qy * qy + qz * qz); r01 = 2 * (qx * qy - qw * qz); r02 = 2 * (qx * qz + qw * qy)
        r10 = 2 * (qx * qy + qw * qz); r11 = 1 - 2 * (qx * qx + qz * qz); r12 = 2 * (qy * qz - qw * qx)
        r20 = 2 * (qx * qz - qw * qy); r21 = 2 * (qy * qz + qw * qx); r22 = 1 - 2 * (qx * qx + qy * qy)
        rx, ry, rz, rvx, rvy, rvz, rax, ray, raz, cx, cy = ref

        # Position loop: desired force (world); its projection on the body z axis is the collective thrust.
        fx = m * (rax - kp * (px - rx) - kv * (vx - rvx))
        fy = m * (ray - kp * (py - ry) - kv * (vy - rvy))
        fz = m * (raz + g - kp * (pz - rz) - kv * (vz - rvz))
        if fz < 0.2 * m * g:  # never ask to thrust downwards or lie on the side
            fz = 0.2 * m * g
        thrust = fx * r02 + fy * r12 + fz * r22
        b1x, b1y, b1z, b2x, b2y, b2z, b3x, b3y, b3z = _attitude(fx, fy, fz, cx, cy)

        # Feed-forward body rate (in the feed-forward frame F) over the coming tick: vee(B - B^T) / (2 dt)
        # with B = F^T F_next, F being the attitude the reference's acceleration alone asks for; the
        # feed-forward angular acceleration is its change since the last tick.
        f = self._next_att if ref is self._next_ref else _attitude(m * rax, m * ray, m * (raz + g), cx, cy)
        n = _attitude(m * ref_next[6], m * ref_next[7], m * (ref_next[8] + g), ref_next[9], ref_next[10])
        self._next_ref, self._next_att = ref_next, n
        f0, f1, f2, f3, f4, f5, f6, f7, f8 = f
        odx = ((f6 * n[3] + f7 * n[4] + f8 * n[5]) - (f3 * n[6] + f4 * n[7] + f5 * n[8])) * half_rate
        ody = ((f0 * n[6] + f1 * n[7] + f2 * n[8]) - (f6 * n[0] + f7 * n[1] + f8 * n[2])) * half_rate
        odz = ((f3 * n[0] + f4 * n[1] + f5 * n[2]) - (f0 * n[3] + f1 * n[4] + f2 * n[5])) * half_rate
        pdx, pdy, pdz = self._rate_ff
        self._rate_ff = (odx, ody, odz)
        adx, ady, adz = (odx - pdx) * rate, (ody - pdy) * rate, (odz - pdz) * rate
        # Both into the world (F o), then below into the body (R^T).
        ox = f0 * odx + f3 * ody + f6 * odz
        oy = f1 * odx + f4 * ody + f7 * odz
        oz = f2 * odx + f5 * ody + f8 * odz
        ax = f0 * adx + f3 * ady + f6 * adz
        ay = f1 * adx + f4 * ady + f7 * adz
        az = f2 * adx + f5 * ady + f8 * adz

        # Attitude error e_R = vee(Rd^T R - R^T Rd) / 2, from A = Rd^T R; rate error e_w = w - R^T F o.
        a01 = b1x * r01 + b1y * r11 + b1z * r21; a10 = b2x * r00 + b2y * r10 + b2z * r20
        a02 = b1x * r02 + b1y * r12 + b1z * r22; a20 = b3x * r00 + b3y * r10 + b3z * r20
        a12 = b2x * r02 + b2y * r12 + b2z * r22; a21 = b3x * r01 + b3y * r11 + b3z * r21
        ewx = wx - (r00 * ox + r10 * oy + r20 * oz)
        ewy = wy - (r01 * ox + r11 * oy + r21 * oz)
        ewz = wz - (r02 * ox + r12 * oy + r22 * oz)

        # PD on SO(3) + w x Jw (gyroscopic) + J * feed-forward angular acceleration.
        mx = -kr0 * 0.5 * (a21 - a12) - kw0 * ewx + (jz - jy) * wy * wz + jx * (r00 * ax + r10 * ay + r20 * az)
        my = -kr1 * 0.5 * (a02 - a20) - kw1 * ewy + (jx - jz) * wz * wx + jy * (r01 * ax + r11 * ay + r21 * az)
        mz = -kr2 * 0.5 * (a10 - a01) - kw2 * ewz + (jy - jx) * wx * wy + jz * (r02 * ax + r12 * ay + r22 * az)
        return self.mixer(thrust, mx, my, mz)
