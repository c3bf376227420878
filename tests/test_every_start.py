"""The every-start protocol: one episode from every grid start of every series, its bias (the signed final
error) and its rows per person, through the Python API and the ``mjfrontal evaluate`` command."""
import json

import numpy as np
import pytest

from mjfrontal.agents import OracleAgent, StayAgent
from mjfrontal.cli import main
from mjfrontal.data import PANS, TILTS
from mjfrontal.evaluation import evaluate, every_start_options


class AlwaysUp:
    """Moves the drone up at every step (action 1 lowers the tilt): it ends at the lowest tilt, -60."""

    name = "always up"

    def act(self, obs, info):
        return 1


def test_every_start_covers_the_grid_of_every_series_once():
    starts = every_start_options((4, 5))
    assert len(starts) == 2 * len(TILTS) * len(PANS) == 182
    assert len({(o["series"], o["tilt"], o["pan"]) for o in starts}) == 182


def test_every_start_reports_the_bias_and_each_person(synthetic_faces):
    common = dict(splits=("train",), faces=synthetic_faces, backend="lookup", progress=False, every_start=True)
    up, stay, oracle = (evaluate(a, **common)[0] for a in (AlwaysUp(), StayAgent(), OracleAgent()))
    n_train = len(synthetic_faces.splits()["train"])
    for r in (up, stay, oracle):
        assert r.protocol == "every-start" and r.episodes == n_train * len(TILTS) * len(PANS)
        assert [p.person for p in r.persons] == list(range(1, n_train // 2 + 1))
        assert all(p.episodes == 2 * len(TILTS) * len(PANS) for p in r.persons)
    # every episode of the always-up agent ends at tilt -60: a bias of -60, all of the error one-signed
    assert up.mean_signed_tilt == -60.0 and up.mean_abs_tilt == 60.0
    assert up.mean_signed_pan == pytest.approx(0.0, abs=1e-12) and up.mean_abs_pan == pytest.approx(
        np.abs(PANS).mean())
    # Stay ends where it starts: the grid's mean, signed 0, and |tilt| the grid's mean |tilt| (30)
    assert stay.mean_signed_tilt == pytest.approx(0.0, abs=1e-12) and stay.mean_abs_tilt == pytest.approx(30.0)
    assert oracle.mean_abs_tilt == oracle.mean_abs_pan == oracle.mean_signed_tilt == 0.0
    assert all(p.mean_signed_tilt == -60.0 for p in up.persons)


def test_the_paper_protocol_reports_the_bias_too(synthetic_faces):
    r = evaluate(AlwaysUp(), splits=("test",), episodes=30, faces=synthetic_faces, backend="lookup",
                 progress=False)[0]
    assert r.protocol == "paper" and r.episodes == 30 and r.mean_signed_tilt == -60.0
    assert sum(p.episodes for p in r.persons) == 30


def test_evaluate_command_every_start(synthetic_hpid, cache_dir, tmp_path, capsys):
    out = tmp_path / "every.json"
    assert main(["evaluate", "--agent", "oracle", "--hpid", str(synthetic_hpid), "--cache-dir", str(cache_dir),
                 "--backend", "lookup", "--every-start", "--split", "test", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["protocol"]["name"] == "every-start"
    stay, oracle = report["results"]
    assert stay["episodes"] == oracle["episodes"] == 5 * 2 * 91 and stay["protocol"] == "every-start"
    assert [p["person"] for p in oracle["persons"]] == [11, 12, 13, 14, 15]
    assert oracle["mean_signed_tilt"] == 0.0
    printed = capsys.readouterr().out
    assert "signed tilt" in printed and "| | | 15 | 182 |" in printed
