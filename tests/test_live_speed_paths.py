"""The live 3D heads' fast paths render what the one-model scene rendered, pixel for pixel: each series' head
compiled alone when first shown, the flown model without heads, the face-box centres from the cache."""
import mujoco  # noqa: E402
import numpy as np
import pytest

from mjfrontal.data.head_detail import HEAD_DETAIL, HEAD_DETAILS
from mjfrontal.data.synthetic import add_head  # mjfrontal first: it sets MUJOCO_GL before mujoco loads
from mjfrontal.data.synthetic.mjcf import face_box_centres
from mjfrontal.data.synthetic.studio import BACKGROUND
from mjfrontal.sim import MujocoBackend, SimParams
from mjfrontal.sim.scene import TEMPLATE, _add_live_view, _spec

SERIES = (0, 7, 22)  # three persons: short hair, long hair, glasses among them


def _eager_model(heads, params, detail):
    """All the heads in one model, as the scene was built before (each series shown by hiding the others); the
    camera aims at the full heads' face boxes at every level of detail."""
    spec = _spec(params, TEMPLATE)
    for s, h in enumerate(heads):
        add_head(spec.body("head").add_body(name=f"live_{s}"), spec, h, prefix=f"live{s}_", group=1, neck=False,
                 detail=HEAD_DETAILS[detail])
    _add_live_view(spec, np.mean(face_box_centres(heads), axis=0).tolist(), BACKGROUND)
    model = spec.compile()
    bodies = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"live_{s}") for s in range(len(heads))]
    return model, [range(model.body_geomadr[b], model.body_geomadr[b] + model.body_geomnum[b]) for b in bodies]


@pytest.mark.parametrize("detail", sorted({"full", HEAD_DETAIL}))
def test_lazily_built_heads_render_as_the_one_model_scene(synthetic_faces, cache_dir, detail):
    heads = [synthetic_faces.heads[s] for s in SERIES]
    grid = synthetic_faces.grid[list(SERIES)]
    params = SimParams()
    model, geoms = _eager_model(heads, params, detail)
    alpha = model.geom_rgba[:, 3].copy()
    data = mujoco.MjData(model)
    eager = mujoco.Renderer(model, 64, 64)
    eager.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 1
    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
        eager.scene.flags[flag] = 0
    opt = mujoco.MjvOption()
    opt.geomgroup[:] = [g == 1 for g in range(len(opt.geomgroup))]
    opt.sitegroup[:] = 0
    cam = mujoco.MjvCamera()
    cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, 0
    rng = np.random.default_rng(4)
    with MujocoBackend(grid, params, heads=heads, head_detail=detail) as backend:
        sc = backend.scene
        assert not any(mujoco.mj_id2name(sc.model, mujoco.mjtObj.mjOBJ_GEOM, g).startswith("live")
                       for g in range(sc.model.ngeom))  # the flown model carries no head
        cam.fixedcamid = sc.gimbal_cam
        seen = set()
        for k in range(24):
            s = k % len(SERIES)
            backend.reset(s, float(rng.uniform(-60, 60)), float(rng.uniform(-90, 90)))
            if k % 4 == 3:
                backend.move_to(float(rng.choice([-15.0, 0.0, 15.0])), float(rng.choice([-30.0, 0.0, 30.0])))
            if k % 3 == 2:
                backend.set_head(float(rng.uniform(-20, 20)), float(rng.uniform(-45, 45)))
            lazy = backend.observation()
            seen.add(s)
            drawn, _ = backend.renderer.drawn(backend.data)  # what a video of the scene must draw
            heads_drawn = {(mujoco.mj_id2name(drawn, mujoco.mjtObj.mjOBJ_GEOM, g) or "").split("_")[0]
                           for g in range(drawn.ngeom)} - {""}
            assert {h for h in heads_drawn if h.startswith("live")} == {f"live{s}"}
            assert backend.scene.live_heads.built() == tuple(sorted(seen))  # a head is compiled when first shown
            model.geom_rgba[:, 3] = 0.0
            model.geom_rgba[geoms[s], 3] = alpha[geoms[s]]
            data.qpos[:] = backend.data.qpos
            model.body_quat[sc.head_body] = sc.model.body_quat[sc.head_body]
            model.cam_fovy[sc.gimbal_cam] = sc.model.cam_fovy[sc.gimbal_cam]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_camlight(model, data)
            eager.update_scene(data, cam, opt)
            eager.scene.nlight = 1
            np.testing.assert_array_equal(lazy, eager.render(), err_msg=f"frame {k}, series {SERIES[s]}")
    eager.close()


def test_face_box_centres_are_cached_as_computed(synthetic_faces, cache_dir):
    heads = synthetic_faces.heads[:2]
    centres = face_box_centres(heads, cache_dir=cache_dir)
    spec = mujoco.MjSpec()
    for s, h in enumerate(heads):
        points = add_head(spec.worldbody.add_body(name=f"h{s}"), spec, h, prefix=f"h{s}_").points
        assert np.array_equal(centres[s], (points.min(axis=0) + points.max(axis=0)) / 2)
    entries = list(cache_dir.glob("face-boxes-v*"))
    assert entries and (entries[0] / "centres.npy").is_file()
