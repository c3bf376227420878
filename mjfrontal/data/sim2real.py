"""The sim-to-real training set: many procedural persons, a calibrated capture, randomised sessions.

``sim2real_faces(spec)`` is what an agent meant for real faces trains on with no real image: the persons of
several procedural exports photographed with ``spec.capture`` (see the README's Sim-to-real section for what
was calibrated and on what), each training series followed by ``spec.sessions`` kornia-randomised copies
(:mod:`mjfrontal.data.kornia_sessions`). The last ``held_out`` persons of every export are kept apart as the set's
test split, each series followed by ``held_out_sessions`` randomised copies of its own (other draws than the
training copies'): that is where a run selects its checkpoint, so no real pixel enters training or model
selection, and a checkpoint is chosen for persons and looks it has not seen.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .crops import check_crop
from .faceset import FaceSet
from .grid import SERIES_PER_PERSON
from .kornia_sessions import kornia_sessions
from .synthetic.capture import Capture
from .synthetic.dataset import PERSONS, load_synthetic

# Calibrated on the real persons 1-10 only (docs/sim2real-recipe.md says how): heads turn less in tilt than the
# marker they look at; the real frontal is seen as our head is from below (rule 24-4: the pitch at which the
# final tilt's bias crosses zero); the HPID's face box sits further towards the back of the head at profile, and
# where dlib's landmarks place it on the face. Each series is shot in its own randomised studio (lamps, wall) on
# procedural skin and hair textures. The main job's geometry before rule 24-4 (sim2real-dqn-v2) is the recipe
# sim2real-detector's capture.
SIM2REAL_GEOMETRY = Capture(tilt_gain=0.6, head_pitch=20.0, box_shift=0.15, box_raise=0.06, box_scale=0.95)
SIM2REAL_CAPTURE = replace(SIM2REAL_GEOMETRY, random_studio=True, texture=1.0)


@dataclass(frozen=True)
class Sim2RealSpec:
    """How the sim-to-real set is made (a data set's specification; a training run's is a recipe,
    :mod:`mjfrontal.training.recipes`)."""
    seeds: tuple[int, ...] = (0, 1, 2)  # procedural exports, PERSONS persons each
    capture: Capture = field(default_factory=lambda: SIM2REAL_CAPTURE)
    sessions: int = 8  # randomised copies of every training series
    strength: float = 1.0  # of the kornia randomisation
    held_out: int = 2  # last persons of each export: the test split
    # randomised copies of each held-out series in the test split: the unrandomised held-out persons saturate
    # (a DQN reaches their full reward) and stop telling checkpoints apart
    held_out_sessions: int = 2
    crop: str = "annotated"  # the studio's face boxes, or "detector": the face detector's box on each frame

    def __post_init__(self):
        object.__setattr__(self, "seeds", tuple(self.seeds))
        if not self.seeds or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in self.seeds):
            raise ValueError(f"Sim2RealSpec.seeds must be ints >= 0, got {self.seeds!r}")
        check_crop(self.crop)
        if isinstance(self.held_out, bool) or not isinstance(self.held_out, int) \
                or not 1 <= self.held_out < PERSONS:
            raise ValueError(f"Sim2RealSpec.held_out must be an int in [1, {PERSONS - 1}], got {self.held_out!r}")
        for name in ("sessions", "held_out_sessions"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"Sim2RealSpec.{name} must be an int >= 0, got {value!r}")


def sim2real_faces(spec: Sim2RealSpec = Sim2RealSpec(), cache_dir=None, workers: int = 2,
                   progress: bool = True) -> FaceSet:
    """The training persons (originals, then the randomised copies), then the held-out persons."""
    exports = [load_synthetic(seed=s, capture=spec.capture, cache_dir=cache_dir, workers=workers,
                              progress=progress, crop=spec.crop) for s in spec.seeds]
    cut = SERIES_PER_PERSON * (PERSONS - spec.held_out)
    train = np.concatenate([np.asarray(e.crops[:cut]) for e in exports])
    held_out = np.concatenate([np.asarray(e.crops[cut:]) for e in exports])
    pooled = FaceSet(crops=train, views=train, source=" + ".join(e.source for e in exports))
    if spec.sessions:
        pooled = kornia_sessions(pooled, tuple(range(pooled.n_series)), spec.sessions, spec.strength,
                                  progress=progress)
    if spec.held_out_sessions:  # seed 1: other draws than the training copies' (seed 0)
        held = FaceSet(crops=held_out, views=held_out, source="held out")
        held_out = kornia_sessions(held, tuple(range(held.n_series)), spec.held_out_sessions, spec.strength,
                                    seed=1, progress=progress).crops
    crops = np.concatenate([pooled.crops, held_out])
    return FaceSet(crops=crops, views=crops, train_persons=pooled.n_series // SERIES_PER_PERSON,
                   source=f"sim-to-real set: {pooled.source}; held out: the last {spec.held_out} persons "
                          f"of each export, with {spec.held_out_sessions} randomised copies")
