"""The live heads' levels of detail: what each level builds, the rule that chose the default (docs/benchmarks.md),
and the ids' versions: v0 draws the full heads, v1 the default level, the billboard the same in both."""
import gymnasium as gym
import numpy as np
import pytest

import mjfrontal  # noqa: F401  (registers the ids)
from mjfrontal.data.grid import PAN_RANGE, TILT_RANGE
from mjfrontal.data.head_detail import HEAD_DETAIL, HEAD_DETAILS
from mjfrontal.data.synthetic.parts import build
from mjfrontal.data.synthetic.procedural import ProceduralHeads
from mjfrontal.data.synthetic.shape import geodesic
from mjfrontal.envs import FrontalShotEnv
from mjfrontal.sim import MujocoBackend

LEVELS = list(HEAD_DETAILS)  # from the full mesh to the coarsest


@pytest.mark.parametrize("n", [1, 3, 24])
def test_geodesic_sphere_is_closed_and_faces_outward(n):
    mesh = geodesic(n)
    v, f = mesh.vertices, mesh.faces
    assert len(f) == 20 * n * n and len(v) == 10 * n * n + 2 and mesh.is_watertight
    assert np.allclose(np.linalg.norm(v, axis=1), 1.0)
    normal = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert (np.einsum("ij,ij->i", normal, v[f].mean(axis=1)) > 0).all()


def test_each_level_draws_fewer_triangles(synthetic_faces):
    for p in synthetic_faces.heads[:4]:
        counts = [sum(len(m.faces) for m in build(p, HEAD_DETAILS[name]).meshes) for name in LEVELS]
        assert counts == sorted(counts, reverse=True) and len(set(counts)) == len(counts), counts
    # the face boxes (the camera's aim) are the full heads' at every level
    heads = tuple(synthetic_faces.heads[:4])
    full = ProceduralHeads(heads, detail="full").face_centres()
    assert all(np.array_equal(ProceduralHeads(heads, detail=name).face_centres(), full) for name in LEVELS)


def _frames(faces, detail, poses):
    with MujocoBackend(faces.grid, heads=faces.heads, head_detail=detail) as backend:
        out = []
        for series, tilt, pan in poses:
            backend.reset(series, tilt, pan)
            out.append(backend.observation())
    return np.stack(out).astype(np.int16)


def test_the_default_is_the_coarsest_level_within_the_rule(synthetic_faces):
    """The rule of docs/benchmarks.md on its own 300 poses: mean abs <= 1 grey level, p99 <= 24 against full."""
    rng = np.random.default_rng(0)
    n = 300
    poses = list(zip(rng.integers(0, synthetic_faces.n_series, n).tolist(), rng.uniform(*TILT_RANGE, n).tolist(),
                     rng.uniform(*PAN_RANGE, n).tolist(), strict=True))
    full = _frames(synthetic_faces, "full", poses)
    coarser = LEVELS[LEVELS.index(HEAD_DETAIL) + 1]
    within = {}
    for level in (HEAD_DETAIL, coarser):
        diff = np.abs(_frames(synthetic_faces, level, poses) - full)
        within[level] = diff.mean() <= 1.0 and np.percentile(diff, 99) <= 24
    assert within == {HEAD_DETAIL: True, coarser: False}


def test_v0_draws_the_full_heads_and_v1_the_default_level(synthetic_faces, cache_dir):
    envs = {v: gym.make(f"mjfrontal/FrontalShotContinuous-{v}", dataset="synthetic", cache_dir=str(cache_dir))
            for v in ("v0", "v1")}
    try:
        assert {v: e.unwrapped.backend.scene.live_heads.heads.detail for v, e in envs.items()} == \
            {"v0": "full", "v1": HEAD_DETAIL}
        obs = {v: e.reset(seed=2, options={"series": 7, "tilt": 10.0, "pan": -35.0})[0] for v, e in envs.items()}
    finally:
        for e in envs.values():
            e.close()
    assert np.array_equal(obs["v0"], _frames(synthetic_faces, "full", [(7, 10.0, -35.0)])[0])
    assert not np.array_equal(obs["v0"], obs["v1"]) and np.abs(obs["v0"].astype(int) - obs["v1"]).mean() < 3


def test_the_billboard_is_the_same_in_v0_and_v1(synthetic_hpid, cache_dir):
    episodes = {}
    for v in ("v0", "v1"):
        env = gym.make(f"mjfrontal/FrontalShot-v{v[1]}", hpid=str(synthetic_hpid), cache_dir=str(cache_dir))
        try:
            frames = [env.reset(seed=5)[0]] + [env.step(a)[0] for a in (4, 1, 2, 0, 3)]
        finally:
            env.close()
        episodes[v] = np.stack(frames)
    assert np.array_equal(episodes["v0"], episodes["v1"])


def test_an_unknown_level_is_refused_naming_the_levels():
    with pytest.raises(ValueError, match=r"head_detail must be one of \('full', .*got 'ultra'"):
        FrontalShotEnv(dataset="synthetic", head_detail="ultra")
