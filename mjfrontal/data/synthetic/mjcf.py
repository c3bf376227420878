"""Adding a procedural head to any MjSpec body: its materials, mesh assets and geoms, all named ``prefix + ...``.

The head is purely visual (contype = conaffinity = 0) and adds no lights or cameras; the body's frame is the
head frame (origin at the head centre, face along +x, +z up). Geom masses are set explicitly (about 5 kg in all)
so that a head on a moving body weighs what a head does. A scene that has its own neck passes ``neck=False``.
``texture`` > 0 puts procedural skin and hair textures (``texture.py``) of that strength on the skin and hair
meshes; 0, the default, adds exactly the flat-coloured head it always did.
``detail`` (:data:`~mjfrontal.data.head_detail.HEAD_DETAILS`) is the skull's level of detail and the
tessellation of the model's primitives: a level other than "full" sets the spec's ``visual.quality``, which holds
for the whole model (the live heads' render models hold their head alone).
``face_box_centres`` gives where the face boxes of a set of heads are centred without building them again.
"""
from __future__ import annotations

import hashlib
from typing import NamedTuple

import mujoco
import numpy as np

from ..head_detail import HEAD_DETAILS, Detail
from .head import HeadParams
from .parts import build
from .texture import hair_texture, skin_texture, spherical_uv

_MASS = {"skull": 4.0, "neck": 1.0}  # kg; every other part 10 g
_KINDS = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "ellipsoid": mujoco.mjtGeom.mjGEOM_ELLIPSOID,
          "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE}


class FacePoints(NamedTuple):
    """Skin points of the face region (brow to chin, cheek to cheek) and their normals, in the head frame."""

    points: np.ndarray
    normals: np.ndarray


def add_head(body: mujoco.MjsBody, spec: mujoco.MjSpec, params: HeadParams, prefix: str = "head_",
             group: int = 0, neck: bool = True, texture: float = 0.0,
             detail: Detail = HEAD_DETAILS["full"]) -> FacePoints:
    """Add head ``params`` to ``body`` of ``spec``; returns the face points (for face boxes)."""
    g = build(params, detail)
    if detail.primitives is not None:
        spec.visual.quality.numslices, spec.visual.quality.numstacks = detail.primitives
    for part, mat in g.materials.items():
        spec.add_material(name=prefix + part, rgba=list(mat.rgba), specular=mat.specular,
                          shininess=mat.shininess, reflectance=0.0)
    textured = _add_textures(spec, params, g.materials, prefix, texture) if texture else {}
    for m in g.meshes:
        mesh = spec.add_mesh(name=prefix + m.name)
        mesh.uservert = np.asarray(m.vertices, np.float32).ravel()
        mesh.usernormal = np.asarray(m.normals, np.float32).ravel()
        mesh.userface = np.asarray(m.faces, np.int32).ravel()
        if m.part in textured:
            uv, corners = spherical_uv(m.vertices, m.faces)
            mesh.usertexcoord = uv.ravel()
            mesh.userfacetexcoord = corners.ravel()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL  # shells are open surfaces
        body.add_geom(name=prefix + m.name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh.name,
                      material=textured.get(m.part, prefix + m.part), contype=0, conaffinity=0, group=group,
                      mass=_MASS.get(m.name, 0.01))
    for pr in g.primitives:
        if pr.name == "neck" and not neck:
            continue
        geom = body.add_geom(name=prefix + pr.name, type=_KINDS[pr.kind], material=prefix + pr.part,
                             contype=0, conaffinity=0, group=group, mass=_MASS.get(pr.name, 0.01))
        geom.size[:len(pr.size)] = pr.size
        if pr.fromto is not None:
            geom.fromto = list(pr.fromto)
        else:
            geom.pos, geom.quat = list(pr.pos), list(pr.quat)
    return FacePoints(g.face_points, g.face_normals)


def _add_textures(spec: mujoco.MjSpec, params: HeadParams, materials: dict, prefix: str,
                  strength: float) -> dict[str, str]:
    """The textured skin and hair materials (for meshes only: the primitives keep the flat ones), by part."""
    out = {}
    for part, make in (("skin", skin_texture), ("hair", hair_texture)):
        image = make(params, strength)
        name = prefix + part + "_tex"
        spec.add_texture(name=name, type=mujoco.mjtTexture.mjTEXTURE_2D, width=image.shape[1],
                         height=image.shape[0], nchannel=3, data=image.ravel())
        mat = materials[part]
        material = spec.add_material(name=name, rgba=[1, 1, 1, mat.rgba[3]], specular=mat.specular,
                                     shininess=mat.shininess, reflectance=0.0, texuniform=False)
        material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = name
        out[part] = name
    return out


FACE_BOX_VERSION = 2  # bump when build() moves the face points (2: trimesh meshes)


def face_box_centres(heads, cache_dir=None) -> np.ndarray:
    """(n, 3) float64: the centre of each head's face box (brow to chin, cheek to cheek) in its head frame.

    Building a head's geometry takes tens of milliseconds, so the centres of a set of heads are kept in the
    cache (one small checked entry per set, keyed by the heads' parameters) and in this process."""
    from ..cache import cache_root, load_or_build

    heads = tuple(heads)
    key = hashlib.sha256(repr((FACE_BOX_VERSION, heads)).encode()).hexdigest()[:20]
    if key not in _CENTRES:
        def compute():
            points = [build(p).face_points for p in heads]
            return {"centres": np.array([(q.min(axis=0) + q.max(axis=0)) / 2 for q in points])}, {"heads": len(heads)}

        arrays, _ = load_or_build(cache_root(cache_dir) / f"face-boxes-v{FACE_BOX_VERSION}-{key}", ("centres",),
                                  compute)
        _CENTRES[key] = np.array(arrays["centres"], np.float64)
    return _CENTRES[key].copy()


_CENTRES: dict[str, np.ndarray] = {}
