"""The geometry of a procedural head as plain numpy meshes and primitives in the head frame (no MuJoCo).

The skull is a smooth union of a few ellipsoids (cranium, face, jaw, chin) projected along the directions of an
icosphere whose vertices are gathered towards the face (+x), so the face gets about twice the resolution of the
back. Facial relief (eye sockets, brow ridge, nose, cheekbones, lips, chin) is displacement along the normal.

Everything with its own colour (hair, brows, beard, lips, the mouth's line, nostrils) is a *shell*: the skull
pushed out along its normals by a thickness that is negative outside the part's region, so the depth test draws
the part's outline where the shell crosses the skin, as smoothly as the interpolation between vertices.
Faces of a shell that lie wholly inside the skull are dropped.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import trimesh

from ..head_detail import HEAD_DETAILS, Detail
from .head import HeadParams

SUBDIVISIONS = 5
FOCUS = 0.62  # how strongly icosphere vertices are pulled towards the face (0: uniform)
FOCUS_AXIS = (1.0, 0.0, -0.35)  # the direction of the nose tip, where the mesh is finest


@dataclass(frozen=True)
class Mesh:
    name: str
    vertices: np.ndarray  # (N, 3) float
    faces: np.ndarray     # (M, 3) int, counter-clockwise seen from outside
    normals: np.ndarray   # (N, 3)
    part: str             # key into Geometry.materials


@dataclass(frozen=True)
class Primitive:
    name: str
    kind: str             # "sphere", "ellipsoid" or "capsule"
    size: tuple           # MuJoCo geom size
    pos: tuple = (0.0, 0.0, 0.0)
    quat: tuple = (1.0, 0.0, 0.0, 0.0)
    fromto: tuple | None = None
    part: str = "skin"


@dataclass(frozen=True)
class Material:
    rgba: tuple
    specular: float = 0.1
    shininess: float = 0.2


@dataclass
class Geometry:
    meshes: list[Mesh] = field(default_factory=list)
    primitives: list[Primitive] = field(default_factory=list)
    materials: dict[str, Material] = field(default_factory=dict)
    face_points: np.ndarray | None = None   # (K, 3) skin points of the face region, for the face box
    face_normals: np.ndarray | None = None  # (K, 3)


# --- small numerical helpers ---------------------------------------------------------------------------

def smoothstep(e0, e1, x):
    t = np.clip((np.asarray(x, float) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _gauss(dy, dz, sy, sz):
    return np.exp(-(dy / sy) ** 2 - (dz / sz) ** 2)


def _ellipsoid_sdf(p, centre, radii):
    """An approximate signed distance to an ellipsoid (exact on its surface, smooth elsewhere)."""
    q = (p - centre) / radii
    k0 = np.sqrt(np.einsum("...i,...i->...", q, q))
    q /= radii
    k1 = np.sqrt(np.einsum("...i,...i->...", q, q))
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-9)


def bisect(inside, lo, hi, iterations: int = 22):
    """Vectorised bisection for the boundary of ``inside(t)`` (True at ``lo``, False at ``hi``)."""
    lo, hi = np.asarray(lo, float).copy(), np.asarray(hi, float).copy()
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        ins = inside(mid)
        lo, hi = np.where(ins, mid, lo), np.where(ins, hi, mid)
    return 0.5 * (lo + hi)


def _smin(a, b, k):
    h = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - h * h * k / 4.0


def _quat_from_matrix(r: np.ndarray) -> tuple:
    w = np.sqrt(max(1e-12, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    return (float(w), float((r[2, 1] - r[1, 2]) / (4 * w)), float((r[0, 2] - r[2, 0]) / (4 * w)),
            float((r[1, 0] - r[0, 1]) / (4 * w)))


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def geodesic(frequency: int) -> trimesh.Trimesh:
    """The icosahedron with each face cut into frequency^2 triangles on a flat barycentric grid, projected onto
    the unit sphere (any face count 20 n^2, where the icosphere's subdivisions step by 4x)."""
    ico = trimesh.creation.icosahedron()
    corners, n = np.asarray(ico.vertices), frequency
    ij = [(i, j) for i in range(n + 1) for j in range(n + 1 - i)]
    index = {p: k for k, p in enumerate(ij)}
    w = np.array([(i, j, n - i - j) for i, j in ij], float) / n
    local = [(index[i, j], index[i + 1, j], index[i, j + 1]) for i in range(n) for j in range(n - i)]
    local += [(index[i + 1, j], index[i + 1, j + 1], index[i, j + 1]) for i in range(n) for j in range(n - i - 1)]
    local = np.array(local)
    v = np.concatenate([w @ corners[face] for face in ico.faces])
    f = np.concatenate([local + k * len(ij) for k in range(len(ico.faces))])
    mesh = trimesh.Trimesh(v / np.linalg.norm(v, axis=1, keepdims=True), f, process=False)
    mesh.merge_vertices()  # the points shared by neighbouring faces
    return mesh


@lru_cache(maxsize=8)
def sphere(subdiv: int = SUBDIVISIONS, focus: float = FOCUS, axis: tuple = FOCUS_AXIS,
           frequency: int | None = None):
    """Unit directions and faces of an icosphere (or, with ``frequency``, the geodesic sphere of that many
    divisions per edge) whose angle a from ``axis`` is mapped to a - focus*sin(a)."""
    ico = trimesh.creation.icosphere(subdivisions=subdiv) if frequency is None else geodesic(frequency)
    u, f = np.array(ico.vertices), np.array(ico.faces, np.int64)
    ax = np.asarray(axis, float) / np.linalg.norm(axis)
    cos = np.clip(u @ ax, -1, 1)
    perp = u - cos[:, None] * ax
    norm = np.linalg.norm(perp, axis=1, keepdims=True)
    perp = perp / np.maximum(norm, 1e-12)
    a = np.arccos(cos)
    a = a - focus * np.sin(a)
    u = np.cos(a)[:, None] * ax + np.sin(a)[:, None] * perp
    u.setflags(write=False)
    f.setflags(write=False)
    return u, f


def vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (trimesh's default, Trimesh.vertex_normals, weights by angle instead)."""
    return trimesh.geometry.mean_vertex_normals(len(v), f, trimesh.triangles.cross(v[f]))


# --- the skull -----------------------------------------------------------------------------------------

class Skull:
    """The head's implicit base shape (a smooth union of ellipsoids) for one subject."""

    def __init__(self, p: HeadParams):
        d, w, h = p.depth, p.width, p.height
        self.blobs = [  # (centre, radii)
            ((-0.012 * d, 0.0, 0.016 * h), (0.100 * d, 0.077 * w, 0.101 * h)),          # cranium
            ((0.034 * d, 0.0, -0.014 * h), (0.058 * d, 0.070 * w * p.face_width, 0.070 * h)),  # face
            ((0.022 * d, 0.0, -0.058 * h), (0.066 * d, 0.058 * w * p.face_width * p.jaw, 0.048 * h)),  # jaw
            ((0.062 * d * p.chin, 0.0, -0.086 * h), (0.025 * d, 0.027 * w * p.jaw, 0.020 * h)),  # chin
        ]
        self.k = 0.022

    def sdf(self, pts: np.ndarray) -> np.ndarray:
        d = None
        for c, r in self.blobs:
            e = _ellipsoid_sdf(pts, np.asarray(c), np.asarray(r))
            d = e if d is None else _smin(d, e, self.k)
        return d

    def radial(self, u: np.ndarray) -> np.ndarray:
        """The surface point along each unit direction (the shape is star-shaped about the origin)."""
        r = bisect(lambda t: self.sdf(u * t[:, None]) < 0, np.full(len(u), 0.02), np.full(len(u), 0.25))
        return u * r[:, None]

    def ray(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Distance from ``origin`` (inside the skull) to the surface along each unit direction."""
        return bisect(lambda t: self.sdf(origin + dirs * t[:, None]) < 0, np.zeros(len(dirs)),
                      np.full(len(dirs), 0.3))

    def normal(self, pts: np.ndarray) -> np.ndarray:
        e = 1e-5
        g = np.stack([self.sdf(pts + d) - self.sdf(pts - d) for d in np.eye(3) * e], -1)
        return g / np.linalg.norm(g, axis=-1, keepdims=True)

    def front_x(self, y, z) -> np.ndarray:
        """x of the front surface at (y, z)."""
        y, z = np.broadcast_arrays(np.asarray(y, float), np.asarray(z, float))
        return bisect(lambda x: self.sdf(np.stack([x, y, z], -1)) < 0, np.zeros(y.shape), np.full(y.shape, 0.3))


def eye_centre(p: HeadParams, skull: Skull, side: int) -> np.ndarray:
    """Centre of the eyeball on ``side`` (+1 the person's left, -1 the right)."""
    x = float(skull.front_x(side * p.eye_spacing, p.eye_height))
    return np.array([x - 0.0028 - p.eye_radius, side * p.eye_spacing, p.eye_height])


def _to_sphere(base: np.ndarray, n: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """How far along the normal each point must move to reach the sphere's outer side (nan if never)."""
    oc = base - centre
    b = np.einsum("ij,ij->i", oc, n)
    disc = b * b - (np.einsum("ij,ij->i", oc, oc) - radius ** 2)
    return np.where(disc >= 0, -b + np.sqrt(np.maximum(disc, 0)), np.nan)


def _relief(p: HeadParams, base: np.ndarray, n: np.ndarray, skull: Skull) -> np.ndarray:
    """Displacement along the normal (metres) of the base skull points: sockets, brows, nose, lips, chin."""
    x, y, z = base.T
    front = smoothstep(0.15, 0.45, n[:, 0]) * smoothstep(0.0, 0.03, x)
    ay = np.abs(y)
    dy, dz = ay - p.eye_spacing, z - p.eye_height
    d = np.zeros(len(base))
    # eye sockets: a broad shallow hollow; in the lid opening the skin wraps just under the eyeball
    d -= 0.0025 * _gauss(dy, dz - 0.001, 0.020, 0.013)
    q = np.hypot(dy / 0.0125, (dz - 0.0006 * dy / 0.0125) / p.eye_open)
    opening = smoothstep(1.15, 0.8, q)
    near = opening > 0
    for side in (1, -1):
        sel = near & (np.sign(y) == side)
        t = _to_sphere(base[sel], n[sel], eye_centre(p, skull, side), p.eye_radius)
        lid = np.where(np.isnan(t), -0.013, np.minimum(t - 0.0008, d[sel]))
        d[sel] += opening[sel] * (lid - d[sel])
    # brow ridge, and a hint of a crease above the lid
    d += 0.0030 * _gauss(dy + 0.002, dz - p.brow_height, 0.022, 0.007)
    d += 0.0015 * _gauss(y, dz - 0.012, 0.010, 0.012)  # glabella
    # cheekbones
    d += p.cheeks * _gauss(ay - 0.042, z - (p.eye_height - 0.022), 0.017, 0.014)
    # nose: a ridge from the bridge to the tip, then tucked back to the upper lip
    top = p.eye_height + 0.006
    t = (top - z) / p.nose_length
    ridge = np.where(t < 1, 0.06 + 0.94 * np.clip(t, 0, 1) ** 1.5, np.exp(-((t - 1) / 0.13) ** 2))
    ridge *= smoothstep(-0.25, 0.0, t)
    half = 0.0075 + (p.nose_width * 0.85 - 0.0075) * np.clip(t, 0, 1) ** 1.5
    d += p.nose_depth * ridge * np.exp(-(ay / half) ** 2.4)
    tip_z = top - p.nose_length
    d += 0.0025 * _gauss(y, z - tip_z - 0.002, 0.007, 0.007)  # tip bulb
    d += 0.35 * p.nose_depth * _gauss(ay - p.nose_width * 0.8, z - tip_z - 0.003, 0.0055, 0.0055)  # alae
    # lips
    mz = p.mouth_height + p.smile * (y / p.mouth_width) ** 2
    lens = smoothstep(1.05, 0.7, ay / p.mouth_width)
    d += 0.0040 * lens * _gauss(0, z - mz - 0.0035, 1, 0.0045)
    d += 0.0045 * lens * _gauss(0, z - mz + 0.5 * p.lip_thickness, 1, 0.6 * p.lip_thickness)
    d -= 0.0012 * lens * _gauss(0, z - mz, 1, 0.0018)
    # chin
    d += 0.003 * _gauss(y, z - (p.mouth_height - 0.027), 0.016, 0.010)
    return d * front


@dataclass
class Surface:
    """The displaced skull: vertices, normals, faces, and per-vertex front coordinates (base y, z)."""

    v: np.ndarray
    n: np.ndarray
    f: np.ndarray
    base: np.ndarray
    base_n: np.ndarray


def skull_surface(p: HeadParams, skull: Skull, detail: Detail = HEAD_DETAILS["full"]) -> Surface:
    u, f = sphere(frequency=detail.frequency)
    base = skull.radial(u)
    bn = vertex_normals(base, f)
    v = base + bn * _relief(p, base, bn, skull)[:, None]
    return Surface(v=v, n=vertex_normals(v, f), f=np.asarray(f), base=base, base_n=bn)


def face_point(p: HeadParams, skull: Skull, y, z) -> tuple[np.ndarray, np.ndarray]:
    """Points of the displaced skull at front coordinates (y, z), and the base normals there."""
    base = np.stack(np.broadcast_arrays(skull.front_x(y, z), np.asarray(y, float), np.asarray(z, float)), -1)
    base = base.reshape(-1, 3)
    n = skull.normal(base)
    return base + n * _relief(p, base, n, skull)[:, None], n


def shell(s: Surface, name: str, part: str, thickness: np.ndarray) -> Mesh | None:
    """The skull pushed out by ``thickness`` (metres, per vertex); faces wholly under the skin are dropped."""
    keep = (thickness[s.f] > -3e-4).any(axis=1)
    if not keep.any():
        return None
    mesh = trimesh.Trimesh(s.v + s.n * thickness[:, None], s.f[keep], process=False)
    mesh.remove_unreferenced_vertices()  # keeps the vertices' order
    v, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    return Mesh(name, v, faces, vertex_normals(v, faces), part)
