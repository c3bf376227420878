"""Head models (mjfrontal.data.heads): the sim flies around any kind of head that has the protocol's three members;
the procedural heads are one kind, and a FaceSet's HeadParams are taken as that kind."""
from __future__ import annotations

from dataclasses import dataclass

import mujoco  # noqa: E402  (after mjfrontal, which sets MUJOCO_GL)
import numpy as np
import pytest

from mjfrontal.data.heads import HeadModel, head_model
from mjfrontal.data.synthetic import subject
from mjfrontal.data.synthetic.procedural import ProceduralHeads
from mjfrontal.data.synthetic.studio import BACKGROUND
from mjfrontal.sim import MujocoBackend
from mjfrontal.sim.scene import build_scene


def _faces(n: int) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (n, 7, 13, 64, 64, 3), dtype=np.uint8)


@dataclass(frozen=True)
class BallHeads:
    """A head kind written in a test, as a user would write one: each series a ball of its own colour."""

    colours: tuple
    background: tuple = (0.2, 0.6, 0.3)

    def __len__(self) -> int:
        return len(self.colours)

    def add(self, series, spec, body, prefix, group):
        spec.add_material(name=prefix + "skin", rgba=[*self.colours[series], 1.0])
        body.add_geom(name=prefix + "ball", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.05, 0, 0],
                      material=prefix + "skin", contype=0, conaffinity=0, group=group)

    def face_centres(self) -> np.ndarray:
        return np.zeros((len(self.colours), 3))


def test_a_new_head_kind_is_flown_as_the_procedural_heads_are():
    heads = BallHeads(((0.9, 0.1, 0.1), (0.1, 0.1, 0.9)))
    assert isinstance(heads, HeadModel) and head_model(heads) is heads
    with MujocoBackend(_faces(2), heads=heads) as backend:
        frames = []
        for series in (0, 1):
            backend.reset(series, 0.0, 30.0)
            frames.append(backend.observation().astype(int))
        assert backend.scene.live_heads.built() == (0, 1)
    red, blue = frames
    centre = (slice(28, 36), slice(28, 36))
    assert red[centre][..., 0].min() > red[centre][..., 2].max() + 50  # series 0's ball, lit by the drone's lamp
    assert blue[centre][..., 2].min() > blue[centre][..., 0].max() + 50
    for frame in frames:  # the ball (10 cm) inside the frame (live_frame, 15 cm), on the head kind's green wall
        for corner in (frame[0, 0], frame[-1, -1]):
            assert corner[1] > corner[0] + 40 and corner[1] > corner[2] + 40, corner


def test_procedural_head_params_are_the_procedural_kind():
    params = (subject(1), subject(2))
    heads = head_model(params)
    assert isinstance(heads, ProceduralHeads) and isinstance(heads, HeadModel)
    assert heads.params == params and len(heads) == 2 and heads.background == BACKGROUND
    assert head_model(list(params)) == heads and head_model(None) is None
    centres = heads.face_centres()
    assert centres.shape == (2, 3) and centres[:, 0].min() > 0.05  # in front of the head centre


@pytest.mark.parametrize("bad, message", [
    ((subject(1), "x"), r"heads\[1\] is a str, expected a HeadParams"),
    ((), "non-empty sequence of HeadParams, got tuple"),
    ("heads", "got str"),
    (3, "got int"),
])
def test_bad_heads_are_named(bad, message):
    with pytest.raises(ValueError, match=message):
        head_model(bad)


def test_a_head_per_series():
    with pytest.raises(ValueError, match=r"one head per series \(3\), got 2"):
        build_scene(_faces(3), heads=BallHeads(((1, 0, 0), (0, 1, 0))))
