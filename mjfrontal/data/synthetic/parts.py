"""The parts of a procedural head (hair, brows, beard, lips, eyes, ears, neck, glasses) and ``build(params)``.

Part outlines are masks over the skull's front coordinates: the base (undisplaced) y and z of each skull
vertex, with z = 0 at the head centre and the eyes near z = ``eye_height``.
"""
from __future__ import annotations

import numpy as np
import trimesh

from ..head_detail import HEAD_DETAILS, Detail
from .head import HeadParams
from .shape import (
    Geometry,
    Material,
    Mesh,
    Primitive,
    Skull,
    Surface,
    _gauss,
    _quat_from_matrix,
    _rot,
    eye_centre,
    face_point,
    shell,
    skull_surface,
    smoothstep,
    sphere,
    vertex_normals,
)


def build(p: HeadParams, detail: Detail = HEAD_DETAILS["full"]) -> Geometry:
    """All meshes, primitives and materials of head ``p``, in the head frame, the skull and its shells at
    ``detail``'s sphere."""
    skull = Skull(p)
    s = skull_surface(p, skull, detail)
    g = Geometry(materials=_materials(p))
    x, y, z = s.base.T
    phi = np.degrees(np.abs(np.arctan2(y, x)))  # 0 at the face, 180 at the back
    hair = _hair_thickness(p, s, phi)
    # skin faces under at least 2 mm of hair are never seen: leave them out
    hidden = (hair[s.f] > 0.002).all(axis=1)
    g.meshes.append(Mesh("skull", s.v, s.f[~hidden], s.n, "skin"))

    for name, part, t in (("lips", "lips", _lips(p, s)), ("nostrils", "mouth", _nostrils(p, s)),
                          ("brows", "brow", _brows(p, s))):
        mesh = shell(s, name, part, t)
        if mesh is not None:
            g.meshes.append(mesh)
    g.meshes.append(_mouth(p, skull))
    beard = _beard(p, s, phi)
    if beard is not None:
        g.meshes.append(beard)
    g.meshes.extend(_hair(p, s, skull, hair))
    g.primitives.extend(_eyes(p, skull))
    g.meshes.extend(_lashes(p, skull))
    if p.hair_style != "long":  # long hair covers the ears
        ears = _ears(p, skull)
        g.primitives.extend(e for e in ears if isinstance(e, Primitive))
        g.meshes.extend(e for e in ears if isinstance(e, Mesh))
    g.primitives.append(Primitive("neck", "capsule", (0.054 * p.width * p.jaw ** 0.5,),
                                  fromto=(-0.02, 0, -0.04, -0.01, 0, -0.30)))
    if p.glasses:
        g.meshes.extend(_glasses(p, skull))
        g.primitives.extend(_lenses(p, skull))

    # The face region for the face box: brow to chin, cheek to cheek.
    top = p.eye_height + p.brow_height + 0.008
    reach = np.where(z < p.eye_height - 0.01, 78, 55)  # cheeks reach back to the ears, not the temples
    region = (x > 0.0) & (phi < reach) & (z < top) & (s.base_n[:, 2] > -0.6)
    g.face_points, g.face_normals = s.v[region], s.n[region]
    return g


def _materials(p: HeadParams) -> dict[str, Material]:
    skin = tuple(p.skin)
    hair = tuple(p.hair_colour)
    # stubble is skin darkened towards the hair colour
    beard = hair if p.beard != "stubble" else tuple(0.9 * (0.72 * np.asarray(skin) + 0.28 * np.asarray(hair)))
    return {
        "skin": Material(skin + (1,), 0.12, 0.25),
        "skin_dark": Material(tuple(0.7 * np.asarray(skin)) + (1,), 0.05, 0.2),
        "lips": Material(tuple(p.lips) + (1,), 0.25, 0.4),
        "mouth": Material((0.22, 0.07, 0.07, 1), 0.05, 0.1),
        "eye_white": Material((0.93, 0.91, 0.87, 1), 0.5, 0.8),
        "iris": Material(tuple(p.iris) + (1,), 0.5, 0.8),
        "pupil": Material((0.02, 0.02, 0.02, 1), 0.6, 0.9),
        "lashes": Material((0.07, 0.05, 0.04, 1), 0.1, 0.2),
        "hair": Material(hair + (1,), 0.22, 0.35),
        "brow": Material(tuple(p.brow_colour) + (1,), 0.05, 0.1),
        "beard": Material(beard + (1,), 0.1, 0.2),
        "glasses": Material(tuple(p.glasses_colour) + (1,), 0.6, 0.7),
        "lens": Material((0.80, 0.88, 0.95, 0.10), 0.3, 0.9),
    }


# --- colour shells ----------------------------------------------------------------------------------------

def _mouth_line(p: HeadParams, y):
    return p.mouth_height + p.smile * (y / p.mouth_width) ** 2


def _lips(p: HeadParams, s: Surface) -> np.ndarray:
    _, y, z = s.base.T
    r = np.clip(np.abs(y) / p.mouth_width, 0, 1.5)
    mz = _mouth_line(p, y)
    upper = mz + 0.75 * p.lip_thickness * np.sqrt(np.clip(1 - r ** 2, 0, 1)) * (1 - 0.25 * _gauss(y, 0, 0.004, 1))
    lower = mz - p.lip_thickness * np.clip(1 - r ** 2, 0, 1) ** 0.6
    m = smoothstep(upper + 0.0007, upper - 0.0007, z) * smoothstep(lower - 0.0007, lower + 0.0007, z)
    return LIP_LIFT * 2 * m * smoothstep(1.0, 0.9, r) - LIP_LIFT


LIP_LIFT = 0.0008  # the lips' shell stands this far out of the skin


def _mouth(p: HeadParams, skull: Skull) -> Mesh:
    """The line between the lips: a dark tube along the lips' surface, thicker when the mouth is open."""
    y = np.linspace(-0.96, 0.96, 33) * p.mouth_width
    pts, n = face_point(p, skull, y, _mouth_line(p, y))
    r = 0.0008 + 0.5 * p.mouth_open
    pts = pts + n * (LIP_LIFT - 0.3 * r)
    v, f = tube(pts, r, closed=False)
    return Mesh("mouth", v, f, vertex_normals(v, f), "mouth")


def _nostrils(p: HeadParams, s: Surface) -> np.ndarray:
    x, y, z = s.base.T
    tip = p.eye_height + 0.006 - p.nose_length
    m = _gauss(np.abs(y) - 0.5 * p.nose_width, z - (tip - 0.003), 0.0032, 0.0032)
    m = smoothstep(0.45, 0.7, m) * smoothstep(-0.1, -0.45, s.n[:, 2]) * (x > 0.05)
    return 0.0014 * m - 0.0007


def _brows(p: HeadParams, s: Surface) -> np.ndarray:
    x, y, z = s.base.T
    ay = np.abs(y)
    inner, outer = p.eye_spacing - 0.015, p.eye_spacing + 0.021
    a = np.clip((ay - inner) / (outer - inner), 0, 1)
    centre = p.eye_height + p.brow_height + 0.004 * np.sin(np.pi * a ** 0.8) + p.brow_tilt * a
    half = p.brow_thickness * (1 - 0.55 * a) / 2
    m = smoothstep(1.0, 0.65, np.abs(z - centre) / half)
    m *= smoothstep(inner - 0.001, inner + 0.004, ay) * smoothstep(outer + 0.001, outer - 0.004, ay) * (x > 0.03)
    return 0.0022 * m - 0.0009


def _beard(p: HeadParams, s: Surface, phi: np.ndarray) -> Mesh | None:
    if p.beard == "none":
        return None
    x, y, z = s.base.T
    ay = np.abs(y)
    r = ay / p.mouth_width
    mz = _mouth_line(p, y)
    tip = p.eye_height + 0.006 - p.nose_length
    lip_top = mz + 0.75 * p.lip_thickness * np.sqrt(np.clip(1 - r ** 2, 0, 1))
    lips = ((r < 1 + 0.003 / p.mouth_width) & (z > mz - p.lip_thickness - 0.0025) & (z < lip_top + 0.0015))
    lips = lips.astype(float)
    # the moustache: a band above the upper lip, narrower towards the corners
    top = lip_top + 0.0075 - 0.004 * r ** 2
    moustache = smoothstep(p.mouth_width + 0.005, p.mouth_width + 0.001, ay) * \
        smoothstep(lip_top + 0.0003, lip_top + 0.0015, z) * smoothstep(top + 0.0015, top - 0.0015, z) * \
        smoothstep(tip - 0.002, tip - 0.005, z) * (x > 0.04)
    goatee = smoothstep(p.mouth_width + 0.006, p.mouth_width + 0.001, ay) * \
        smoothstep(mz - p.lip_thickness - 0.002, mz - p.lip_thickness - 0.004, z) * (phi < 60)
    goatee = np.maximum(goatee * (1 - lips), moustache)
    # the full beard: below a line from the sideburn to the mouth corner, round the jaw
    a = np.clip((ay - p.mouth_width) / (0.075 - p.mouth_width), 0, 1)
    line = (1 - a) * (p.mouth_height + 0.012) + a * (p.eye_height - 0.018)
    full = smoothstep(line + 0.003, line - 0.003, z) * smoothstep(98, 88, phi)
    full = np.maximum(full * (1 - lips), moustache)
    m = {"stubble": full, "full": full, "moustache": moustache, "goatee": goatee}[p.beard]
    depth = {"stubble": 0.0005, "full": 0.007, "moustache": 0.0025, "goatee": 0.0035}[p.beard]
    noise = 1 + 0.25 * _noise(s.base, p.seed + 7, 500.0) if p.beard != "stubble" else 1.0
    return shell(s, "beard", "beard", (depth + 0.0012) * m * noise - 0.0012)


# --- hair -------------------------------------------------------------------------------------------------

def _noise(pts: np.ndarray, seed: int, freq: float, waves: int = 8) -> np.ndarray:
    """Smooth pseudo-random field in [-1, 1] over 3D points (a sum of random plane waves)."""
    rng = np.random.default_rng([seed, 99])
    k = rng.normal(size=(waves, 3))
    k *= freq / np.linalg.norm(k, axis=1, keepdims=True)
    ph = rng.uniform(0, 2 * np.pi, waves)
    return np.sin(pts @ k.T + ph).sum(1) / np.sqrt(waves / 2) / 2


def _hairline(p: HeadParams, phi: np.ndarray, long: bool) -> np.ndarray:
    """z of the lower edge of the hair per azimuth (degrees from the face)."""
    e = p.eye_height
    f = p.hairline
    if long:
        return np.interp(phi, [0, 30, 60, 72, 90, 180], [f, f + 0.006, f - 0.025, e - 0.02, e - 0.04, -0.07])
    return np.interp(phi, [0, 30, 55, 70, 78, 84, 96, 115, 180],
                     [f, f + 0.008, f - 0.006, e + 0.02, e - 0.012, e - 0.012, e + 0.034, e + 0.02, -0.065])


def _hair_thickness(p: HeadParams, s: Surface, phi: np.ndarray) -> np.ndarray:
    """The hair shell's offset per skull vertex: negative (under the skin) where there is no hair."""
    if p.hair_style == "bald":
        return np.full(len(s.v), -0.0015)
    x, y, z = s.base.T
    line = _hairline(p, phi, p.hair_style == "long")
    m = smoothstep(line - 0.003, line + 0.004, z)
    body = 0.55 + 0.45 * smoothstep(line, line + 0.06, z)
    t = p.hair_thickness * body
    if p.hair_style == "curly":
        t *= 1 + 0.3 * _noise(s.base, p.seed, 380.0, 12)
    else:  # combed strands: fine grooves running back from the hairline
        t *= 1 + 0.05 * np.sin(np.radians(phi) * 80 + 3 * np.sin(z * 60))
    return (t + 0.0015) * m - 0.0015


def _hair(p: HeadParams, s: Surface, skull: Skull, thickness: np.ndarray) -> list:
    if p.hair_style == "bald":
        return []
    long = p.hair_style == "long"
    meshes = [shell(s, "hair", "hair", thickness)]
    if p.hair_style == "bun":
        c = np.array([-0.085 * p.depth, 0.0, 0.07 * p.height])
        return meshes + [_ellipsoid_mesh("bun", c, (0.03, 0.032, 0.028), "hair", p.seed)]
    if long:
        meshes.append(_curtain(p, skull))
    return [mesh for mesh in meshes if mesh is not None]


def _ellipsoid_mesh(name, centre, radii, part, seed) -> Mesh:
    u, f = sphere(3, 0.0)
    v = centre + u * radii * (1 + 0.08 * _noise(u, seed, 9.0))[:, None]
    return Mesh(name, v, np.asarray(f), vertex_normals(v, f), part)


def _curtain(p: HeadParams, skull: Skull) -> Mesh:
    """Long hair falling from the crown round the back and sides: a closed sheet that continues the hair
    shell down the widest part of the head and then hangs straight, a little wavy, to ``hair_length``."""
    phi = np.radians(np.linspace(72, 288, 49))
    d = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], 1)
    back = 0.5 - 0.5 * np.cos(phi)  # 0 at the face, 1 at the back
    z_wide = p.eye_height + 0.01
    z_top = z_wide + 0.05
    rng = np.random.default_rng([p.seed, 5])
    length = p.hair_length * (0.85 + 0.15 * back) + 0.006 * np.sin(phi * 9 + rng.uniform(0, 6))
    rows = np.linspace(0, 1, 26)
    r_wide = skull.ray(np.array([0, 0, z_wide]), d)
    zz, rr = [], []
    for a in rows:
        z_row = np.where(a < 0.25, z_top - a / 0.25 * (z_top - z_wide), z_wide - (a - 0.25) / 0.75 * (z_wide + length))
        z_hug = float(min(z_row.max(), z_top))
        hug = skull.ray(np.array([0, 0, z_hug]), d) if a < 0.25 else r_wide
        fall = max(0.0, (a - 0.25) / 0.75)
        rr.append(hug + 1.08 * p.hair_thickness + 0.012 * fall ** 2 + 0.003 * fall * np.sin(phi * 14 + 2 * a))
        zz.append(z_row)
    zz, rr = np.array(zz), np.array(rr)
    thick = 0.008 - 0.004 * np.clip((rows[:, None] - 0.25) / 0.75, 0, 1)
    outer = np.stack([rr * d[None, :, 0], rr * d[None, :, 1], zz], -1)
    inner = np.stack([(rr - thick) * d[None, :, 0], (rr - thick) * d[None, :, 1], zz], -1)
    return _solid_sheet("hair_long", outer, inner, "hair")


def _grid_faces(rows: int, cols: int, offset: int = 0) -> np.ndarray:
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (i * cols + j).ravel() + offset
    b, c, d = a + cols, a + cols + 1, a + 1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def solidify(outer: np.ndarray, inner: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A closed mesh from an open one (``outer``) and a copy of it (``inner``): walls along the open edges."""
    sheet = trimesh.Trimesh(outer, faces, process=False)
    a, b = sheet.edges[trimesh.grouping.group_rows(sheet.edges_sorted, require_count=1)].T  # as the faces run them
    n = len(outer)
    walls = np.concatenate([np.stack([b, a, a + n], 1), np.stack([b, a + n, b + n], 1)])
    return np.concatenate([outer, inner]), np.concatenate([faces, faces[:, ::-1] + n, walls])


def _solid_sheet(name, outer, inner, part) -> Mesh:
    rows, cols = outer.shape[:2]
    f = _grid_faces(rows, cols)
    v, f = solidify(outer.reshape(-1, 3), inner.reshape(-1, 3), f)
    f = _outward(v, f)
    return Mesh(name, v, f, vertex_normals(v, f), part)


def _outward(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The faces of a closed mesh, turned if need be so that they face outwards (a positive volume)."""
    return f[:, ::-1] if trimesh.Trimesh(v, f, process=False).volume < 0 else f


# --- eyes, ears, glasses ---------------------------------------------------------------------------------

def _eyes(p: HeadParams, skull: Skull) -> list[Primitive]:
    out = []
    r = p.eye_radius
    for side, tag in ((1, "l"), (-1, "r")):
        c = eye_centre(p, skull, side)
        out.append(Primitive(f"eye_{tag}", "sphere", (r,), tuple(c), part="eye_white"))
        out.append(Primitive(f"iris_{tag}", "ellipsoid", (0.0012, 0.006, 0.006), tuple(c + [r - 0.0011, 0, 0]),
                             part="iris"))
        out.append(Primitive(f"pupil_{tag}", "ellipsoid", (0.0012, 0.0022, 0.0022), tuple(c + [r - 0.0008, 0, 0]),
                             part="pupil"))
    return out


def _lashes(p: HeadParams, skull: Skull) -> list[Mesh]:
    """The upper lid's edge: a dark line just above the eye opening."""
    out = []
    for side, tag in ((1, "l"), (-1, "r")):
        a = np.linspace(-1, 1, 17)
        dy = a * 0.0125 * 1.02
        y = side * (p.eye_spacing + dy)
        z = p.eye_height + 0.0006 * a + p.eye_open * 1.08 * np.sqrt(1 - 0.85 * a ** 2)
        pts, n = face_point(p, skull, y, z)
        v, f = tube(pts + n * 0.0002, 0.00075, closed=False, sides=6)
        out.append(Mesh(f"lashes_{tag}", v, f, vertex_normals(v, f), "lashes"))
    return out


def _ears(p: HeadParams, skull: Skull) -> list:
    out = []
    h = p.ear_size
    w = 0.55 * h
    z = p.eye_height - 0.012
    x = -0.004
    for side, tag in ((1, "l"), (-1, "r")):
        ys = float(skull.ray(np.array([x, 0.0, z]), np.array([[0.0, side, 0.0]]))[0])
        rot = _rot("z", -side * p.ear_angle) @ _rot("y", -14)
        attach = np.array([x + 0.6 * w, side * (ys - 0.003), z])
        centre = attach + rot @ np.array([-w, side * 0.002, 0])
        q = _quat_from_matrix(rot)
        out.append(Primitive(f"ear_{tag}", "ellipsoid", (w, 0.0045, h), tuple(centre), q, part="skin"))
        out.append(Primitive(f"concha_{tag}", "ellipsoid", (0.45 * w, 0.003, 0.36 * h),
                             tuple(centre + rot @ np.array([0.2 * w, side * 0.0022, -0.1 * h])), q, part="skin_dark"))
        a = np.radians(np.linspace(-10, 250, 30))  # the helix: the rim round the top and the back
        rim = np.stack([-0.93 * w * np.cos(a + np.pi / 2), np.full_like(a, side * 0.0018),
                        0.94 * h * np.sin(a + np.pi / 2)], 1)
        rim = centre + rim @ rot.T
        v, f = tube(rim, 0.0032, closed=False)
        out.append(Mesh(f"helix_{tag}", v, f, vertex_normals(v, f), "skin"))
    return out


def tube(points: np.ndarray, radius: float, closed: bool, sides: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """A tube of ``radius`` along a polyline (closed into a ring, or capped at both ends).

    (trimesh.creation.sweep_polygon would need shapely, not a dependency, and lays out its own vertices and caps.)"""
    pts = np.asarray(points, float)
    m = len(pts)
    tang = np.roll(pts, -1, 0) - np.roll(pts, 1, 0) if closed else np.gradient(pts, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    ref = np.array([0.0, 0.0, 1.0]) if abs(tang[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    normal = np.cross(tang[0], ref)
    normal /= np.linalg.norm(normal)
    ring = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    verts = []
    for i in range(m):  # parallel transport of the normal along the curve
        normal = normal - tang[i] * (normal @ tang[i])
        normal /= np.linalg.norm(normal)
        binormal = np.cross(tang[i], normal)
        verts.append(pts[i] + radius * (np.cos(ring)[:, None] * normal + np.sin(ring)[:, None] * binormal))
    v = np.concatenate(verts)
    rows = m + 1 if closed else m
    idx = np.arange(rows)[:, None] % m * sides + (np.arange(sides + 1) % sides)[None, :]
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    f = np.concatenate([np.stack([a, d, c], 1), np.stack([a, c, b], 1)])
    if not closed:
        v = np.concatenate([v, pts[[0, -1]]])
        s = np.arange(sides)
        cap0 = np.stack([np.full(sides, m * sides), (s + 1) % sides, s], 1)
        cap1 = np.stack([np.full(sides, m * sides + 1), (m - 1) * sides + s, (m - 1) * sides + (s + 1) % sides], 1)
        f = np.concatenate([f, cap0, cap1])
    return v, _outward(v, f)


def _rim_frame(p: HeadParams, skull: Skull, side: int):
    eye = eye_centre(p, skull, side)
    centre = np.array([eye[0] + p.eye_radius + 0.012, side * (p.eye_spacing + 0.002), p.eye_height - 0.001])
    rot = _rot("z", -side * 8)  # the rims follow the face round a little
    a, b, e = (0.020, 0.019, 2.0) if p.glasses_round else (0.025, 0.016, 4.0)
    return centre, rot, a, b, e


def _glasses(p: HeadParams, skull: Skull) -> list[Mesh]:
    meshes = []
    r = 0.0012
    inner_ends = []
    for side, tag in ((1, "l"), (-1, "r")):
        c, rot, a, b, e = _rim_frame(p, skull, side)
        t = np.linspace(0, 2 * np.pi, 48, endpoint=False)
        cy, sz = np.cos(t), np.sin(t)
        ring = np.stack([np.zeros_like(t), a * np.sign(cy) * np.abs(cy) ** (2 / e),
                         b * np.sign(sz) * np.abs(sz) ** (2 / e)], 1)
        ring = c + ring @ rot.T
        v, f = tube(ring, r, closed=True)
        meshes.append(Mesh(f"glasses_rim_{tag}", v, f, vertex_normals(v, f), "glasses"))
        outer_end = c + rot @ np.array([0, side * a, 0.3 * b])
        inner_ends.append(c + rot @ np.array([0, -side * a, 0.25 * b]))
        ys = float(skull.ray(np.array([-0.005, 0.0, p.eye_height + 0.012]), np.array([[0.0, side, 0.0]]))[0])
        back = np.array([-0.01, side * (ys + 0.002), p.eye_height + 0.012])
        mid = 0.5 * (outer_end + back) + [0, side * 0.006, 0]
        arm = np.array([outer_end, 0.5 * (outer_end + mid), mid, 0.5 * (mid + back), back])
        v, f = tube(arm, r, closed=False, sides=6)
        meshes.append(Mesh(f"glasses_arm_{tag}", v, f, vertex_normals(v, f), "glasses"))
    left, right = inner_ends
    bridge = np.array([left, 0.5 * (left + right) + [0.003, 0, 0.004], right])
    bridge = np.array([bridge[0], 0.5 * (bridge[0] + bridge[1]), bridge[1], 0.5 * (bridge[1] + bridge[2]), bridge[2]])
    v, f = tube(bridge, r, closed=False, sides=6)
    meshes.append(Mesh("glasses_bridge", v, f, vertex_normals(v, f), "glasses"))
    return meshes


def _lenses(p: HeadParams, skull: Skull) -> list[Primitive]:
    out = []
    for side, tag in ((1, "l"), (-1, "r")):
        c, rot, a, b, _ = _rim_frame(p, skull, side)
        out.append(Primitive(f"lens_{tag}", "ellipsoid", (0.0006, 0.97 * a, 0.97 * b), tuple(c),
                             _quat_from_matrix(rot), part="lens"))
    return out
