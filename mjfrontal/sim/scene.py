"""Assembles the MuJoCo scene: the MJCF template (assets/scene.xml, shipped as the package ``mjfrontal.assets``)
plus what the parameters and the faces decide.

The face billboard: MuJoCo's renderer holds at most 1000 textures (mjMAXTEXTURE), fewer than the 30 series x
91 poses of HPID, so each series is one atlas texture (7 x 13 cells of 64 x 64, the grid's layout) with one
material, and each grid cell is one quad mesh whose texture coordinates cover that cell. Showing pose (s, t, p)
is then two integer writes: the billboard geom's material (series) and mesh (cell); no texture is touched
inside a live render context.

Live heads (``heads=``, a head model: :class:`mjfrontal.data.heads.HeadModel`, such as the procedural heads):
each series is then a real 3D head on the head body, seen at the drone's exact pose. The scene's model (the one
the drone flies in) holds no head: each series' head is compiled, when it is first shown, into a render model of
its own (the same scene with that head alone, :class:`LiveHeads`), which the renderer draws at the flown model's
state. Compiling all 30 heads into one model took seconds and made every physics step pay for their ~600 hidden
geoms.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from ..data.grid import OBS_SIZE
from ..data.heads import HeadModel, head_model
from .orbit import PANS, TILTS, pose_to_position
from .params import SimParams

TEMPLATE = resources.files("mjfrontal.assets") / "scene.xml"  # a Traversable: a file in a wheel or a checkout
FACE_PX = OBS_SIZE  # an atlas cell: one face crop
TEMPLATE_MASS = 1.2  # the template's inertia is for this mass; other masses scale it
ROTORS = ("rotor_fl", "rotor_fr", "rotor_bl", "rotor_br")


def check_faces(faces) -> np.ndarray:
    """The faces array as expected, or a ValueError naming what was expected."""
    expected = f"uint8 RGB array of shape (n_series, {len(TILTS)}, {len(PANS)}, {FACE_PX}, {FACE_PX}, 3)"
    if not isinstance(faces, np.ndarray):
        raise ValueError(f"faces must be a numpy {expected}, got {type(faces).__name__}")
    if faces.dtype != np.uint8:
        raise ValueError(f"faces must be a {expected}, got dtype {faces.dtype}")
    if faces.ndim != 6 or faces.shape[1:] != (len(TILTS), len(PANS), FACE_PX, FACE_PX, 3) or faces.shape[0] < 1:
        raise ValueError(f"faces must be a {expected}, got shape {faces.shape}")
    if faces.shape[0] > 1000:
        raise ValueError(f"faces holds {faces.shape[0]} series; MuJoCo's renderer takes at most 1000 textures")
    return faces


@dataclass(frozen=True)
class Scene:
    """The compiled model and the ids the flight and rendering code need."""

    model: mujoco.MjModel
    n_series: int
    drone_body: int
    head_body: int
    billboard_geom: int
    gimbal_cam: int
    third_person_cam: int
    rotor_actuators: tuple[int, ...]
    cell_mesh0: int          # mesh id of grid cell (0, 0); cell (t, p) is cell_mesh0 + t * len(PANS) + p
    series_material0: int    # material id of series 0; series s is series_material0 + s
    billboard_rot: np.ndarray  # (3, 3) mesh frame -> billboard frame (MuJoCo re-aligns meshes to their axes)
    billboard_off: np.ndarray  # (3,) mesh frame origin in the billboard frame
    live_heads: LiveHeads | None = None  # live heads: each series' render model, compiled on first use


def _atlas(series_faces: np.ndarray) -> np.ndarray:
    """(7, 13, 64, 64, 3) -> one (7*64, 13*64, 3) image, tilt rows top to bottom, pan columns left to right."""
    nt, np_, h, w, c = series_faces.shape
    return np.ascontiguousarray(series_faces.transpose(0, 2, 1, 3, 4).reshape(nt * h, np_ * w, c))


def _add_faces(spec: mujoco.MjSpec, faces: np.ndarray, half: float) -> None:
    nt, np_ = len(TILTS), len(PANS)
    for s in range(faces.shape[0]):
        tex = spec.add_texture(name=f"face_atlas_{s}", type=mujoco.mjtTexture.mjTEXTURE_2D,
                               width=np_ * FACE_PX, height=nt * FACE_PX, nchannel=3)
        tex.colorspace = mujoco.mjtColorSpace.mjCOLORSPACE_LINEAR  # the pixel values are shown as they are
        tex.data = _atlas(faces[s]).tobytes()
        mat = spec.add_material(name=f"face_{s}", emission=1.0, specular=0.0, shininess=0.0, reflectance=0.0,
                                rgba=[1.0, 1.0, 1.0, 1.0])
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    for t in range(nt):
        for p in range(np_):
            mesh = spec.add_mesh(name=f"face_cell_{t}_{p}")
            # Quad in the billboard's x (image right) / y (image up) plane, facing +z (towards the camera).
            mesh.uservert = [-half, -half, 0.0, half, -half, 0.0, half, half, 0.0, -half, half, 0.0]
            # Texture v = 0 is the atlas' first row, the top of the image: v grows downwards.
            u0, u1 = p / np_, (p + 1) / np_
            v0, v1 = t / nt, (t + 1) / nt
            mesh.usertexcoord = [u0, v1, u1, v1, u1, v0, u0, v0]
            mesh.userface = [0, 1, 2, 0, 2, 3]
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # flat: no volume
    head = spec.body("head")
    head.add_geom(name="billboard", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="face_cell_3_6",
                  material="face_0", contype=0, conaffinity=0, group=1, mass=0.0)


def _add_live_view(spec: mujoco.MjSpec, face_centre: list[float], wall: tuple[float, float, float]) -> None:
    """What the live heads are seen with: the camera's target at the face centre, the wall, the drone's lamp."""
    # The gimbal camera centres the face, as the HPID's face boxes do, not the head's centre.
    spec.body("head").add_body(name="live_face", pos=face_centre)
    spec.camera("gimbal").targetbody = "live_face"
    # The observation sees the head against a plain wall, as in the HPID (a uniform skybox), lit by the
    # drone's own lamp (the headlight moves with the camera, as the HPID's lamps stood by the camera).
    spec.add_texture(name="live_wall", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=16, height=16,
                     rgb1=list(wall), rgb2=list(wall))
    light = spec.visual.headlight
    light.active, light.ambient, light.diffuse, light.specular = 1, [0.30] * 3, [0.55] * 3, [0.05] * 3


class LiveHeads:
    """The render models of the live heads: series ``s`` is the scene (without the face billboard) with head
    ``s`` alone on the head body, compiled on the first ``model(s)`` and kept.

    A render model has the flown model's bodies, camera and lamp, so the flown state (``qpos``, the head's
    turn, the camera's zoom) copied into it renders exactly as it would in one model holding all the heads."""

    def __init__(self, heads: HeadModel, params: SimParams, template, face_centre: list[float]):
        self.heads, self._params, self._template, self._centre = heads, params, template, face_centre
        self._models: dict[int, mujoco.MjModel] = {}

    def __len__(self) -> int:
        return len(self.heads)

    def model(self, series: int) -> mujoco.MjModel:
        if series not in self._models:
            spec = _spec(self._params, self._template)
            body = spec.body("head").add_body(name=f"live_{series}")
            self.heads.add(series, spec, body, prefix=f"live{series}_", group=1)
            _add_live_view(spec, self._centre, self.heads.background)
            self._models[series] = spec.compile()
        return self._models[series]

    def built(self) -> tuple[int, ...]:
        """The series whose render model has been compiled so far."""
        return tuple(sorted(self._models))


def _spec(params: SimParams, template) -> mujoco.MjSpec:
    """The template with the parameters applied: drone, rotors, head pose, camera, buffer; no faces."""
    spec = mujoco.MjSpec.from_string(template.read_text())
    spec.option.timestep = params.timestep
    spec.visual.global_.offwidth = params.obs_size
    spec.visual.global_.offheight = params.obs_size

    head = spec.body("head")
    head.pos = list(params.head_pos)
    yaw = math.radians(params.head_yaw)
    head.quat = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]

    drone = spec.body("drone")
    drone.pos = pose_to_position(0.0, 0.0, params.radius, center=params.head_pos, head_yaw=params.head_yaw).tolist()
    drone.mass = params.mass
    drone.inertia = (np.asarray(drone.inertia) * (params.mass / TEMPLATE_MASS)).tolist()
    hover = params.mass * -float(spec.option.gravity[2]) / 4.0
    for name in ROTORS:
        spec.actuator(name).ctrlrange = [0.0, params.thrust_max_ratio * hover]
    spec.camera("gimbal").fovy = params.fovy
    return spec


def build_scene(faces: np.ndarray, params: SimParams | None = None,
                template: str | os.PathLike | resources.abc.Traversable = TEMPLATE, heads=None,
                head_detail: str | None = None) -> Scene:
    """Compile the scene for these faces ((n_series, 7, 13, 64, 64, 3) uint8) and parameters.

    ``template``: the MJCF to start from (default the shipped one; it names no other file).
    ``heads``: a head model (:class:`mjfrontal.data.heads.HeadModel`, or one procedural ``HeadParams`` per
    series) to fly around live 3D heads instead of the face billboard.
    ``head_detail``: the procedural heads' level of detail (a key of
    :data:`~mjfrontal.data.head_detail.HEAD_DETAILS`; None: their own, by default ``HEAD_DETAIL``).
    """
    params = params or SimParams()
    faces = check_faces(faces)
    heads = head_model(heads, head_detail)
    if heads is not None and len(heads) != faces.shape[0]:
        raise ValueError(f"heads must hold one head per series ({faces.shape[0]}), got {len(heads)}")
    if isinstance(template, (str, os.PathLike)):
        template = Path(template)
    spec = _spec(params, template)
    _add_faces(spec, faces, 0.5 * params.face_size)
    live = None if heads is None else _add_live_heads(spec, heads, params, template)
    model = spec.compile()
    if live is not None:  # the billboard stays hidden: nothing shows the faces' crops around a live head
        model.geom_rgba[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "billboard"), 3] = 0.0
    _set_drag(model, params)
    return _scene(model, template, faces.shape[0], live)


def _add_live_heads(spec: mujoco.MjSpec, heads: HeadModel, params: SimParams, template) -> LiveHeads:
    """The flown scene's view of the live heads (the camera aims at their mean face centre), and their render
    models, built later."""
    centre = np.mean(heads.face_centres(), axis=0).tolist()
    _add_live_view(spec, centre, heads.background)
    return LiveHeads(heads, params, template, centre)


def _set_drag(model: mujoco.MjModel, params: SimParams) -> None:
    dof = model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "drone")]
    model.dof_damping[dof:dof + 3] = params.linear_drag  # world-frame linear velocity
    model.dof_damping[dof + 3:dof + 6] = params.angular_drag  # body-frame angular velocity


def _scene(model: mujoco.MjModel, template, n_series: int, live: LiveHeads | None) -> Scene:
    """The compiled model's ids, each checked to be there (else the template lacks it)."""
    def oid(kind, name):
        i = mujoco.mj_name2id(model, kind, name)
        if i < 0:
            raise RuntimeError(f"scene template {template} lacks {kind.name} {name!r}")
        return i

    obj = mujoco.mjtObj
    mesh0, mat0 = _face_ids(model, n_series, oid)
    rot, off = _billboard_frame(model, mesh0)
    return Scene(
        model=model, n_series=n_series, drone_body=oid(obj.mjOBJ_BODY, "drone"),
        head_body=oid(obj.mjOBJ_BODY, "head"), billboard_geom=oid(obj.mjOBJ_GEOM, "billboard"),
        gimbal_cam=oid(obj.mjOBJ_CAMERA, "gimbal"), third_person_cam=oid(obj.mjOBJ_CAMERA, "third_person"),
        rotor_actuators=tuple(oid(obj.mjOBJ_ACTUATOR, n) for n in ROTORS), cell_mesh0=mesh0,
        series_material0=mat0, billboard_rot=rot, billboard_off=off, live_heads=live)


def _face_ids(model: mujoco.MjModel, n_series: int, oid) -> tuple[int, int]:
    """The ids of grid cell (0, 0)'s mesh and series 0's material, checked to start consecutive runs (the
    renderer shows cell (t, p) and series s by adding to them)."""
    obj = mujoco.mjtObj
    mesh0 = oid(obj.mjOBJ_MESH, "face_cell_0_0")
    mat0 = oid(obj.mjOBJ_MATERIAL, "face_0")
    cells = [oid(obj.mjOBJ_MESH, f"face_cell_{t}_{p}") for t in range(len(TILTS)) for p in range(len(PANS))]
    series = [oid(obj.mjOBJ_MATERIAL, f"face_{s}") for s in range(n_series)]
    if cells != list(range(mesh0, mesh0 + len(cells))) or series != list(range(mat0, mat0 + len(series))):
        raise RuntimeError("the face meshes / materials did not compile to consecutive ids")
    return mesh0, mat0


def _billboard_frame(model: mujoco.MjModel, mesh0: int) -> tuple[np.ndarray, np.ndarray]:
    """The face quads' mesh frame in the billboard frame: (3, 3) rotation and (3,) origin."""
    # MuJoCo moves each mesh to its own principal frame; the quads are alike, so they all moved alike.
    cells = slice(mesh0, mesh0 + len(TILTS) * len(PANS))
    if np.ptp(model.mesh_quat[cells], axis=0).max() > 1e-12 or np.ptp(model.mesh_pos[cells], axis=0).max() > 1e-12:
        raise RuntimeError("the face quads compiled to different mesh frames")
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.mesh_quat[mesh0])
    return rot.reshape(3, 3), model.mesh_pos[mesh0].copy()
