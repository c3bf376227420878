import pytest

from mjfrontal.data import PANS, POSES, TILTS, person_of, series_id, split_series
from mjfrontal.envs.reward import EpisodeReward, frontal_error, raw_reward


def test_grid_matches_hpid():
    assert TILTS == (-60, -30, -15, 0, 15, 30, 60)
    assert PANS == tuple(range(-90, 91, 15)) and len(PANS) == 13
    assert len(POSES) == 93 and POSES[0] == (-90, 0) and POSES[-1] == (90, 0) and POSES[46] == (0, 0)


def test_series_indexing_and_split():
    assert series_id(1, 1) == 0 and series_id(1, 2) == 1 and series_id(15, 2) == 29
    assert person_of(0) == 1 and person_of(29) == 15
    s = split_series(15)
    assert s["train"] == tuple(range(20)) and s["test"] == tuple(range(20, 30))
    assert split_series(15, train_persons=12)["test"] == tuple(range(24, 30))
    with pytest.raises(ValueError, match="train_persons"):
        split_series(15, train_persons=15)


def test_raw_reward_matches_authors_formula():
    for tilt in TILTS:
        for pan in PANS:
            e = (tilt / 60) ** 2 + (pan / 90) ** 2  # the authors' un-halved error and reward
            r = (2 - e) / 2
            authors = 0 if r < 0.95 else (r - 0.95) / 0.05
            assert raw_reward(frontal_error(tilt, pan)) == pytest.approx(authors, abs=1e-12)
    assert raw_reward(frontal_error(0, 0)) == 1.0 and raw_reward(frontal_error(0, 30)) == 0.0


def test_target_moves_the_error():
    assert frontal_error(30, -45, target=(30, -45)) == 0.0
    assert frontal_error(0, 0, target=(30, 0)) == pytest.approx(0.125)


def test_reference_bonus_starts_at_third_step():
    r = EpisodeReward("reference")
    r.reset(frontal_error(0, 30))
    # errors fall at every step: no bonus on steps 1 and 2, +0.1 from step 3
    assert r(frontal_error(0, 15)) == pytest.approx(raw_reward(frontal_error(0, 15)))
    assert r(frontal_error(0, 0)) == pytest.approx(1.0)
    assert r(frontal_error(0, 15)) == pytest.approx(raw_reward(frontal_error(0, 15)) - 0.15)
    assert r(frontal_error(0, 0)) == pytest.approx(1.1)
    assert r(frontal_error(0, 0)) == pytest.approx(1.0)


def test_paper_bonus_compares_with_start_error():
    r = EpisodeReward("paper")
    r.reset(frontal_error(0, 30))
    assert r(frontal_error(0, 15)) == pytest.approx(raw_reward(frontal_error(0, 15)) + 0.1)
    assert r(frontal_error(0, 30)) == pytest.approx(-0.15)
    with pytest.raises(ValueError, match="reward variant"):
        EpisodeReward("eq9")


def test_steadiness_counts_overshoots_and_back_and_forth_not_jitter():
    import numpy as np

    from mjfrontal.evaluation.protocol import steadiness

    def one(tilt, pan):
        return np.stack([np.asarray(tilt, float), np.asarray(pan, float)], axis=-1)[None]

    assert steadiness(one([30, 15, 0, 0, 0], [45, 30, 15, 0, 0])) == (0.0, 0.0)  # straight in, then still
    assert steadiness(one([0] * 5, [15, 0, 15, 0, 15])) == (0.0, 3.0)  # hopping: no overshoot, 3 reversals
    assert steadiness(one([0] * 5, [10, -5, 4, -3, 2])) == (4.0, 3.0)  # ringing around frontal
    assert steadiness(one([0.2, -0.3, 0.1, -0.2], [0.1, -0.1, 0.2, -0.4])) == (0.0, 0.0)  # hover jitter
    assert steadiness(one([0] * 4, [40, -40, 40, -40])) == (0.0, 0.0)  # far from frontal: not counted
