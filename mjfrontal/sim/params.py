"""Parameters of the simulated shoot: orbit geometry, physics and control rates, move profile, rendering."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..data.grid import OBS_SIZE
from .orbit import HEAD_POS


@dataclass(frozen=True)
class ControllerGains:
    """Gains of the cascaded controller, as natural frequencies (rad/s) and damping ratios.

    The position loop is scaled by the mass and the attitude loop by the inertia, so the closed loops behave
    like second-order systems with these frequencies whatever the airframe.
    """

    pos_freq: float = 7.0
    pos_damping: float = 0.9
    att_freq: float = 28.0
    att_damping: float = 0.8
    yaw_freq: float = 10.0
    yaw_damping: float = 0.9


@dataclass(frozen=True)
class SimParams:
    """Everything the simulation layer can be tuned by; the defaults are the documented nominal setup.

    Geometry:
        radius: nominal orbit radius around the head centre (m).
        head_pos: world position of the head centre, which is the orbit centre (m).
        head_yaw: yaw of the head frame about world z (deg); the face looks along the head frame's +x.
        face_size: side of the square face billboard (m); with ``radius`` it fixes the camera's field of view.
        live_frame: side of the square the camera frames round a live 3D head's face centre (m): brow to
            chin and cheek to cheek, as the HPID's face boxes frame it.
    Physics and control:
        timestep: physics step (s). 10 ms, one step per control tick, keeps the drone within 1 cm of the
            sphere (docs/simulator.md measures it against 5 ms).
        control_hz: controller rate; ``timestep`` must divide its period (substeps per control tick).
        mass: drone mass (kg); the template's inertia is scaled with it.
        thrust_max_ratio: per-rotor thrust limit as a multiple of the per-rotor hover thrust.
        linear_drag / angular_drag: damping of the drone's free joint (N s/m and N m s/rad), a simple drag model.
    Moves (``move_to``): a degree-7 rest-to-rest profile along the sphere whose duration is the shortest that
        respects ``move_max_acc`` (path acceleration, m/s^2), ``move_max_fall_acc`` (its vertical part: falling
        at nearly g leaves no thrust to steer with), ``move_max_snap`` (m/s^4, which sets the angular
        acceleration the rotors must give) and ``move_max_speed`` (m/s), but at least ``move_min_time`` (s).
        The move ends when the drone is within ``settle_pos_tol`` (m) of the target and slower than
        ``settle_vel_tol`` (m/s), or when ``move_time_cap`` (s, the decision cap) has passed.
    Rates (``fly_rates``): commanded tilt/pan rates are clipped to +-``rate_limit`` (deg/s) and reached with an
        angular acceleration of at most ``rate_acc`` (deg/s^2) changing at most ``rate_jerk`` (deg/s^3); the
        reference brakes in time to stop at the tilt/pan bounds.
    Rendering:
        obs_size: side of the square observation (px).
        view_size: side of each of the two panels of ``view()`` (px).
        auto_zoom: keep the billboard exactly filling the observation whatever the drone's distance, as the
            paper's face crop resized to 64 x 64 does; off, the field of view stays the nominal one.
    """

    radius: float = 1.5
    head_pos: tuple[float, float, float] = HEAD_POS
    head_yaw: float = 0.0
    face_size: float = 0.25
    live_frame: float = 0.15

    timestep: float = 0.01
    control_hz: float = 100.0
    mass: float = 1.2
    thrust_max_ratio: float = 2.5
    linear_drag: float = 0.05
    angular_drag: float = 0.002
    gains: ControllerGains = field(default_factory=ControllerGains)

    move_max_acc: float = 8.0
    move_max_fall_acc: float = 5.0
    move_max_snap: float = 2000.0
    move_max_speed: float = 2.5
    move_min_time: float = 0.2
    move_time_cap: float = 3.0
    settle_pos_tol: float = 0.01
    settle_vel_tol: float = 0.02

    rate_limit: float = 60.0
    rate_acc: float = 120.0
    rate_jerk: float = 600.0

    obs_size: int = OBS_SIZE
    view_size: int = 256
    auto_zoom: bool = True

    def __post_init__(self):
        positive = ("radius", "face_size", "live_frame", "timestep", "control_hz", "mass", "move_max_acc", "move_max_fall_acc", "move_max_snap", "move_max_speed",
                    "move_time_cap", "settle_pos_tol", "settle_vel_tol", "rate_limit", "rate_acc", "rate_jerk")
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"SimParams.{name} must be a finite number > 0, got {value!r}")
        if len(self.head_pos) != 3 or not all(math.isfinite(v) for v in self.head_pos):
            raise ValueError(f"SimParams.head_pos must be 3 finite numbers, got {self.head_pos!r}")
        if self.thrust_max_ratio <= 1.0:
            raise ValueError(f"SimParams.thrust_max_ratio must be > 1 (able to lift), got {self.thrust_max_ratio}")
        if abs(self.substeps * self.timestep * self.control_hz - 1.0) > 1e-9:
            raise ValueError(f"SimParams.timestep ({self.timestep}) must divide the control period "
                             f"(1/{self.control_hz} s) into a whole number of steps")
        if self.radius <= self.face_size:
            raise ValueError(f"SimParams.radius ({self.radius}) must exceed face_size ({self.face_size})")
        for name in ("obs_size", "view_size"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 8):
                raise ValueError(f"SimParams.{name} must be an int >= 8, got {getattr(self, name)!r}")

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return max(1, round(1.0 / (self.control_hz * self.timestep)))

    @property
    def control_dt(self) -> float:
        return self.substeps * self.timestep

    @property
    def fovy(self) -> float:
        """Vertical field of view (deg) at which the billboard exactly fills the frame at the nominal radius."""
        return math.degrees(2.0 * math.atan(0.5 * self.face_size / self.radius))
