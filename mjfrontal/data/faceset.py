"""FaceSet: the face images of every series and pose, the one thing every backend and agent reads."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .grid import GRID_POSE_INDEX, OBS_SHAPE, POSE_INDEX, SERIES_PER_PERSON, person_of, split_series


@dataclass(frozen=True)
class FaceSet:
    """Face crops (the agent's 64x64 input) and large views (for display) of every series and HPID pose.

    crops: (n_series, 93, 64, 64, 3) uint8 RGB, poses ordered as ``grid.POSES``.
    views: (n_series, 93, V, V, 3) uint8 RGB, the whole frame resized for display.
    heads: for the procedural heads, the ``HeadParams`` of each series (the MuJoCo backend then flies around
        the live 3D heads instead of the billboard of these images).
    train_persons: the set's own train/test split by person, where it has one that is not the paper's
        (e.g. the sim-to-real set: its generated training persons, then its held-out ones).
    """

    crops: np.ndarray
    views: np.ndarray
    source: str
    heads: tuple | None = None  # procedural sets: the HeadParams of each series, for live 3D rendering
    train_persons: int | None = None
    if TYPE_CHECKING:  # not a field: made by __post_init__
        grid: np.ndarray

    def __post_init__(self):
        if self.crops.ndim != 5 or self.crops.shape[1:] != (len(POSE_INDEX), *OBS_SHAPE):
            raise ValueError(f"crops must have shape (n_series, 93, 64, 64, 3), got {self.crops.shape}")
        if self.views.shape[:2] != self.crops.shape[:2]:
            raise ValueError(f"views {self.views.shape} and crops {self.crops.shape} disagree on series/poses")
        if self.heads is not None and len(self.heads) != self.crops.shape[0]:
            raise ValueError(f"heads holds {len(self.heads)} entries for {self.crops.shape[0]} series")
        # The MDP grid as one contiguous array: (n_series, 7, 13, 64, 64, 3).
        object.__setattr__(self, "grid", np.ascontiguousarray(self.crops[:, np.asarray(GRID_POSE_INDEX)]))

    @property
    def n_series(self) -> int:
        return self.crops.shape[0]

    @property
    def n_persons(self) -> int:
        return person_of(self.n_series - 1)

    def crop(self, series: int, tilt: int, pan: int) -> np.ndarray:
        return self.crops[series, self._pose(tilt, pan)]

    def view(self, series: int, tilt: int, pan: int) -> np.ndarray:
        return self.views[series, self._pose(tilt, pan)]

    def splits(self, train_persons: int | None = None) -> dict[str, tuple[int, ...]]:
        """The train/test series by person (:func:`~mjfrontal.data.grid.split_series`): the one
        ``train_persons`` names, else the set's own, else the paper's split for the HPID's 15 persons."""
        if self.n_series % SERIES_PER_PERSON:
            raise ValueError(f"{self.source} holds {self.n_series} series, not {SERIES_PER_PERSON} per person: "
                             "it has no split by person (use split 'all' or explicit series)")
        if train_persons is None:
            train_persons = self.train_persons
        return split_series(self.n_persons, train_persons, source=self.source)

    def fingerprint(self) -> dict:
        """What a run records of its data set, to refuse resuming it on another: the source, the persons and
        series, the set's own split, and the SHA-256 of the crops (the agent's input, as decoded) and of the
        procedural heads' parameters (what the mujoco backend renders live)."""
        crops = hashlib.sha256(np.ascontiguousarray(self.crops).data).hexdigest()
        heads = None if self.heads is None else hashlib.sha256(repr(tuple(self.heads)).encode()).hexdigest()
        return {"source": self.source, "persons": self.n_persons, "series": self.n_series,
                "train_persons": self.train_persons, "crops_sha256": crops, "heads_sha256": heads}

    def _pose(self, tilt: int, pan: int) -> int:
        try:
            return POSE_INDEX[(int(tilt), int(pan))]
        except KeyError:
            raise KeyError(f"no HPID pose tilt={tilt}, pan={pan}") from None
