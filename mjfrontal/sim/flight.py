"""Flying the drone on the orbit sphere: hover placement, moves to a pose, and commanded tilt/pan rates.

Each control tick reads the free joint's state, evaluates the reference, runs the controller and steps the
physics ``substeps`` times. The loop runs in compiled code (``flight.c`` through :mod:`.native`), one call per
move or rate command, where it builds; the Python loop below is its reference, flown where it does not (and
with ``native=False``): both give the same flights. The metrics of a flight are plain Python values:

    settled        moves: the drone came within settle_pos_tol of the target and below settle_vel_tol (the
                   move returns at that tick); rates: it ended that close to the reference (position, velocity)
    settle_time    s from the start until settled (the whole flight when it did not settle)
    sim_time       s simulated
    move_time      s of the reference profile (moves; the duration asked for with rates)
    max_sphere_dev largest distance from the nominal sphere during the flight (m)
    max_track_err  largest distance from the reference position (m)
    mean_thrust / max_thrust   total rotor thrust over the flight, mean and peak (N)
    impulse        time integral of the total thrust (N s)
    collided       any contact of the drone during the flight
    warnings       MuJoCo warnings raised during the flight (0 in normal operation)
    tilt, pan      the drone's actual relative pose at the end (deg)
"""
from __future__ import annotations

import ctypes
import math

import mujoco

from . import native as _native
from .controller import GeometricController
from .orbit import check_pose, pose_to_point, pose_to_position, position_to_pose
from .params import SimParams
from .scene import Scene
from .trajectory import RateReference, SphereMove


class Flight:
    """Flies the scene's drone (the model's only free body) with the cascaded controller.

    ``native``: None (the default) flies the compiled loop where it builds and the Python one otherwise, saying
    so once per process; True requires the compiled loop (a :class:`~.native.FlightBuildError` if it did not
    build); False flies the Python reference. The attribute ``native`` says which one flies and may be set
    between flights (both keep the same state).
    """

    def __init__(self, scene: Scene, data: mujoco.MjData, params: SimParams, native: bool | None = None):
        m = scene.model
        if m.nq != 7 or m.nv != 6 or m.nu != 4 or tuple(scene.rotor_actuators) != (0, 1, 2, 3):
            raise ValueError("Flight expects the drone's free joint to be the model's only joint and its four "
                             "rotors to be actuators 0..3")
        self.model, self.data, self.params = m, data, params
        self.head_body = scene.head_body
        self.controller = GeometricController.for_model(m, scene.drone_body, scene.rotor_actuators,
                                                        params.control_dt, params.gains)
        self.center = tuple(float(v) for v in params.head_pos)
        self.rates = RateReference(self.center, params.head_yaw, params.radius, params.rate_acc,
                                   params.rate_jerk, params.control_dt)
        self.hover = self.controller.mixer(self.controller.mass * self.controller.gravity, 0.0, 0.0, 0.0)
        self._native = self._call = None
        if native is None:
            try:
                self.native = _native.available()
            except _native.FlightBuildError as e:  # built, but it cannot fly this model with these bindings
                _native.note_fallback(str(e))
                self.native = False
            if not self.native:
                _native.note_fallback()
        else:
            self.native = native

    @property
    def native(self) -> bool:
        """Whether flights run in the compiled loop (True) or in the Python reference (False)."""
        return self._native

    @native.setter
    def native(self, value: bool) -> None:
        if value and self._call is None:
            self._setup_native()  # a FlightBuildError, saying why, when it did not build
        self._native = bool(value)

    def _setup_native(self) -> None:
        m, d, p, c = self.model, self.data, self.params, self.controller
        lib = _native.library()
        if not (hasattr(m, "_address") and hasattr(d, "_address")):
            raise _native.FlightBuildError(f"mujoco {mujoco.__version__}'s bindings give no raw pointers (_address)")
        if not lib.mjf_check(m._address, d._address, m.nq, m.nv, m.nu, d.qpos.ctypes.data):
            raise _native.FlightBuildError("the compiled flight sees another model or data than Python's")
        cfg = _native._Config()
        (cfg.kp, cfg.kv, cfg.m, cfg.g, cfg.jx, cfg.jy, cfg.jz, cfg.kr0, cfg.kr1, cfg.kr2, cfg.kw0, cfg.kw1,
         cfg.kw2, cfg.half_rate, cfg.rate) = c._k
        cfg.mix[:] = c.mixer._flat
        cfg.top, cfg.yaw_gain = c.mixer.thrust_max, c.mixer._yaw_gain
        cfg.center[:] = self.center
        cfg.radius, cfg.dt, cfg.substeps = p.radius, p.control_dt, p.substeps
        cfg.tol2, cfg.vtol2 = p.settle_pos_tol ** 2, p.settle_vel_tol ** 2
        self._cfg, self._state = cfg, _native._Flight()
        self._call = (lib.mjf_fly, ctypes.c_void_p(m._address), ctypes.c_void_p(d._address), ctypes.byref(cfg),
                      ctypes.byref(self._state))
        for axis, ref in ((self._state.tilt, self.rates.tilt_axis), (self._state.pan, self.rates.pan_axis)):
            axis.lo, axis.hi, axis.acc, axis.jerk_step, axis.dt, axis.gain = (
                ref.lo, ref.hi, ref.acc, ref.jerk_step, ref.dt, ref.gain)

    # -- state -----------------------------------------------------------------------------------------------
    def place(self, tilt: float, pan: float) -> None:
        """Reset the simulation with the drone hovering at rest at (tilt, pan) on the nominal sphere."""
        tilt, pan = check_pose(tilt, pan, "place")
        m, d, p = self.model, self.data, self.params
        mujoco.mj_resetData(m, d)
        d.qpos[0:3] = pose_to_position(tilt, pan, p.radius, center=self.center, head_yaw=p.head_yaw)
        heading = math.radians(pan + p.head_yaw) + math.pi  # nose towards the head
        d.qpos[3:7] = (math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2))
        d.ctrl[:] = self.hover
        mujoco.mj_forward(m, d)
        self.controller.reset()
        self.rates.hold(tilt, pan)

    def turn_head(self, tilt: float, pan: float) -> None:
        """Turn the head body (no joint: its model frame) to face orbit pose (tilt, pan) and update the
        positions and cameras that depend on it. Flights keep the orbit frame, the head's frame at rest."""
        yaw, pitch = math.radians(self.params.head_yaw + pan) / 2, math.radians(tilt) / 2
        cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
        self.model.body_quat[self.head_body] = (cy * cp, -sy * sp, cy * sp, sy * cp)  # qz(yaw) * qy(pitch)
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def pose(self) -> tuple[float, float]:
        return position_to_pose(self.data.qpos[0:3].tolist(), center=self.center, head_yaw=self.params.head_yaw)

    def radius(self) -> float:
        x, y, z = self.data.qpos[0:3].tolist()
        c = self.center
        return math.sqrt((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2)

    # -- flights ---------------------------------------------------------------------------------------------
    def move_to(self, tilt: float, pan: float) -> dict:
        """Fly along the sphere to (tilt, pan); return when settled or after ``move_time_cap``."""
        tilt, pan = check_pose(tilt, pan, "move_to")
        p = self.params
        t0, p0 = self.pose()
        move = SphereMove(self.center, p.head_yaw, (t0, p0, self.radius()), (tilt, pan), p.radius,
                          p.move_max_acc, p.move_max_fall_acc, p.move_max_snap, p.move_max_speed,
                          p.move_min_time)
        dt = p.control_dt
        goal = pose_to_point(tilt, pan, p.radius, center=self.center, head_yaw=p.head_yaw)
        n_max = math.ceil(p.move_time_cap / dt - 1e-9)
        if self.native:
            f = self._state
            f.mode, f.e0, f.a0, f.r0, f.de, f.da, f.dr, f.duration = (0.0, move.e0, move.a0, move.r0, move.de,
                                                                       move.da, move.dr, move.duration)
            f.goal[:] = goal
            metrics = self._fly_native(n_max)
        else:
            metrics = self._fly(lambda k: move(k * dt), n_max, goal)
        metrics["move_time"] = move.duration
        self.rates.hold(tilt, pan)
        return metrics

    def fly_rates(self, tilt_rate: float, pan_rate: float, duration: float) -> dict:
        """Fly the commanded tilt/pan rates (deg/s, clipped to +-rate_limit) for ``duration`` s, keeping within
        tilt [-60, 60] and pan [-90, 90] (the reference brakes to a stop at the bounds). The rates are reached
        smoothly (rate_acc, rate_jerk) and carried over from the previous call."""
        values = (float(tilt_rate), float(pan_rate), float(duration))
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"fly_rates: tilt_rate, pan_rate and duration must be finite, got {values}")
        if values[2] <= 0:
            raise ValueError(f"fly_rates: duration must be > 0 s, got {values[2]}")
        top = self.params.rate_limit
        tc, pc = (max(-top, min(top, v)) for v in values[:2])
        rates = self.rates
        n = max(1, round(values[2] / self.params.control_dt))
        if self.native:
            f = self._state
            f.mode, f.tilt_cmd, f.pan_cmd, f.yaw, f.rate_radius = 1.0, tc, pc, rates.yaw, rates.radius
            for axis, ref in ((f.tilt, rates.tilt_axis), (f.pan, rates.pan_axis)):
                axis.angle, axis.rate, axis.accel = ref.angle, ref.rate, ref.accel
            metrics = self._fly_native(n)
            for axis, ref in ((f.tilt, rates.tilt_axis), (f.pan, rates.pan_axis)):
                ref.angle, ref.rate, ref.accel = axis.angle, axis.rate, axis.accel
        else:
            def reference(k):
                return rates.step(tc, pc) if k else rates.current()

            metrics = self._fly(reference, n, None)
        metrics["move_time"] = values[2]
        return metrics

    def _fly_native(self, n_max: int) -> dict:
        """``_fly`` in one call of the compiled loop, on the reference that ``self._state`` describes; the
        controller's state goes in and comes back."""
        c, f = self.controller, self._state
        f.rate_ff[:] = c._rate_ff
        fly, *args = self._call
        fly(*args, n_max)
        c._rate_ff = tuple(f.rate_ff)
        c._next_ref = c._next_att = None
        return self._metrics(int(f.ticks), bool(f.settled), f.max_dev, f.max_err2, f.impulse, f.max_thrust,
                             bool(f.collided), int(f.warnings), bool(f.finite))

    def _metrics(self, k, settled, max_dev, max_err2, impulse, max_thrust, collided, warnings, finite) -> dict:
        if not finite:
            raise RuntimeError("the drone's simulation diverged (non-finite state)")
        t_end = k * self.params.control_dt
        tilt, pan = self.pose()
        return {
            "settled": settled, "settle_time": t_end, "sim_time": t_end, "move_time": 0.0,
            "max_sphere_dev": max_dev, "max_track_err": math.sqrt(max_err2),
            "mean_thrust": impulse / t_end if t_end > 0 else 0.0, "max_thrust": max_thrust,
            "impulse": impulse, "collided": collided, "warnings": warnings, "tilt": tilt, "pan": pan,
        }

    def _fly(self, reference, n_max: int, goal) -> dict:
        """Control loop over ticks 0..n_max. With a goal position it stops at the first tick where the drone
        is settled there (close and slow); without, it runs all ticks and judges the last one against the
        reference."""
        m, d, p = self.model, self.data, self.params
        qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
        control, step, sub = self.controller, mujoco.mj_step, p.substeps
        cx, cy, cz = self.center
        radius, dt = p.radius, p.control_dt
        tol2, vtol2 = p.settle_pos_tol ** 2, p.settle_vel_tol ** 2
        warnings0 = int(d.warning.number.sum())
        max_dev = max_err2 = impulse = max_thrust = 0.0
        collided = settled = False
        r = reference(0)
        k = 0
        for k in range(n_max + 1):
            px, py, pz, qw, qx, qy, qz = qpos.tolist()
            vx, vy, vz, wx, wy, wz = qvel.tolist()
            ex, ey, ez = px - r[0], py - r[1], pz - r[2]
            err2 = ex * ex + ey * ey + ez * ez
            dev = abs(math.sqrt((px - cx) ** 2 + (py - cy) ** 2 + (pz - cz) ** 2) - radius)
            if dev > max_dev:
                max_dev = dev
            if err2 > max_err2:
                max_err2 = err2
            if goal is not None:
                gx, gy, gz = px - goal[0], py - goal[1], pz - goal[2]
                if gx * gx + gy * gy + gz * gz < tol2 and vx * vx + vy * vy + vz * vz < vtol2:
                    settled = True
                    break
            elif k == n_max and err2 < tol2:
                ux, uy, uz = vx - r[3], vy - r[4], vz - r[5]
                settled = ux * ux + uy * uy + uz * uz < vtol2
            if k == n_max:
                break
            r_next = reference(k + 1)
            f0, f1, f2, f3 = control(px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz, r, r_next)
            ctrl[0], ctrl[1], ctrl[2], ctrl[3] = f0, f1, f2, f3
            total = f0 + f1 + f2 + f3
            impulse += total * dt
            if total > max_thrust:
                max_thrust = total
            step(m, d, sub)
            if d.ncon:
                collided = True
            r = r_next
        mujoco.mj_kinematics(m, d)  # positions of bodies/geoms/cameras for the state we stopped at
        mujoco.mj_camlight(m, d)
        return self._metrics(k, settled, max_dev, max_err2, impulse, max_thrust, collided,
                             int(d.warning.number.sum()) - warnings0, all(math.isfinite(v) for v in qpos.tolist()))
