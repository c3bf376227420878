"""The pose grid of the Head Pose Image Database and the paper's MDP.

HPID (Pointing'04) holds 93 poses per series: tilt in {-60, -30, -15, 0, 15, 30, 60} crossed with pan in
{-90, -75, ..., 90}, plus the two extreme tilts -90 and +90 (pan 0 only). The paper's MDP uses the 7 x 13 = 91
poses of the inner grid.
"""
from __future__ import annotations

import bisect
import math
import numbers
from itertools import pairwise

from ..fields import check_real

TILTS: tuple[int, ...] = (-60, -30, -15, 0, 15, 30, 60)
PANS: tuple[int, ...] = tuple(range(-90, 91, 15))
TILT_INDEX: dict[int, int] = {t: i for i, t in enumerate(TILTS)}
PAN_INDEX: dict[int, int] = {p: i for i, p in enumerate(PANS)}
TILT_RANGE = (float(TILTS[0]), float(TILTS[-1]))  # the continuous poses of the MDP's part of the sphere
PAN_RANGE = (float(PANS[0]), float(PANS[-1]))
OBS_SIZE = 64  # px: the paper's observation is a 64 x 64 RGB face crop, at every pose
OBS_SHAPE = (OBS_SIZE, OBS_SIZE, 3)


def check_target(target, what: str = "target") -> tuple[float, float]:
    """A shot's (tilt, pan) in degrees, checked: two finite numbers on the pose grid's part of the sphere
    (tilt in TILT_RANGE, pan in PAN_RANGE); no drone pose reaches one outside."""
    try:
        if isinstance(target, (str, bytes)):
            raise TypeError
        tilt, pan = target
    except (TypeError, ValueError):
        raise TypeError(f"{what or 'target'} must be (tilt, pan) in degrees, got {target!r}") from None
    prefix = f"{what} " if what else ""
    return check_real(tilt, f"{prefix}tilt", TILT_RANGE), check_real(pan, f"{prefix}pan", PAN_RANGE)


# A pose this close (degrees) to the midpoint of two neighbouring grid values is ON the cell boundary. MuJoCo's
# measured pose misses an exact boundary by a few ulps (7.5 comes back as 7.499999999999999): without the
# band, the lookup and mujoco backends would show different cells there.
TIE_TOL = 1e-9
# The midpoints between neighbouring grid values (the cell boundaries).
_TILT_CUTS = tuple((a + b) / 2 for a, b in pairwise(TILTS))
_PAN_CUTS = tuple((a + b) / 2 for a, b in pairwise(PANS))


def nearest_grid_index(tilt: float, pan: float) -> tuple[int, int]:
    """(tilt index, pan index) of the grid pose nearest to (tilt, pan), the one lookup every layer uses.

    A pose on a cell boundary (within ``TIE_TOL`` of a midpoint) goes to the LOWER grid value: pan 7.5 -> 0,
    pan -7.5 -> -15 (the rule the lookup backend has always had, so no shipped number moves). Poses off the
    grid clamp to its edge.
    """
    return bisect.bisect_left(_TILT_CUTS, tilt - TIE_TOL), bisect.bisect_left(_PAN_CUTS, pan - TIE_TOL)

# Every pose of a series in the order of the HPID file index II (00..92).
POSES: tuple[tuple[int, int], ...] = (
    ((-90, 0),) + tuple((t, p) for t in TILTS for p in PANS) + ((90, 0),)
)
POSE_INDEX: dict[tuple[int, int], int] = {pose: i for i, pose in enumerate(POSES)}
# POSES index of grid cell (tilt index, pan index).
GRID_POSE_INDEX: tuple[tuple[int, ...], ...] = tuple(
    tuple(POSE_INDEX[(t, p)] for p in PANS) for t in TILTS
)
SERIES_PER_PERSON = 2


def series_id(person: int, series: int) -> int:
    """Series index used throughout: person p (1-based), series s (1 or 2) -> 2(p-1) + (s-1)."""
    if person < 1 or series not in (1, 2):
        raise ValueError(f"person must be >= 1 and series 1 or 2, got person={person}, series={series}")
    return SERIES_PER_PERSON * (person - 1) + (series - 1)


def person_of(series: int) -> int:
    """The 1-based person (subject) id of a series index."""
    return series // SERIES_PER_PERSON + 1


PAPER_PERSONS = 15  # the HPID's persons, split 10 train / 5 test by the paper


def split_series(n_persons: int, train_persons: int | None = None, source: str = "the face set"
                 ) -> dict[str, tuple[int, ...]]:
    """Train/test split by person, as in the paper: the first persons train, the rest test.

    With the 15 persons of HPID the default is persons 1-10 (series 0..19) for train and 11-15 (series 20..29)
    for test. Another number of persons has no paper split: ``train_persons`` must then be given, so that a
    folder missing a person does not quietly test on other persons than the paper's.
    """
    if n_persons < 2:
        raise ValueError(f"a train/test split needs at least 2 persons, got {n_persons} in {source}")
    if train_persons is None:
        if n_persons != PAPER_PERSONS:
            raise ValueError(f"{source} holds {n_persons} persons, not the paper's {PAPER_PERSONS} (x "
                             f"{SERIES_PER_PERSON} series), so it has no paper train/test split: name one with "
                             f"train_persons (--train-persons N, N in 1..{n_persons - 1}), or use split 'all'")
        train_persons = math.ceil(2 * n_persons / 3)
    if isinstance(train_persons, bool) or not isinstance(train_persons, numbers.Integral) \
            or not 1 <= train_persons < n_persons:
        raise ValueError(f"train_persons must be an int in [1, {n_persons - 1}], got {train_persons!r}")
    cut = SERIES_PER_PERSON * int(train_persons)
    return {"train": tuple(range(cut)), "test": tuple(range(cut, SERIES_PER_PERSON * n_persons))}
