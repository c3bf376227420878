"""Tracking a moving head: error curves for discrete and continuous agents, the figure and the CSV."""
import csv
import subprocess
import sys

import numpy as np
import pytest

from mjfrontal.agents import OracleAgent, StayAgent
from mjfrontal.evaluation.tracking import plot_tracking, track, write_tracking_csv


def test_oracle_holds_a_turning_head_stay_does_not(synthetic_faces, tmp_path):
    kwargs = dict(episodes=20, steps=30, faces=synthetic_faces, backend="lookup")
    oracle = track(OracleAgent(), "turn", 5.0, **kwargs)
    stay = track(StayAgent(), "turn", 5.0, **kwargs)
    assert oracle.tilt.shape == oracle.pan.shape == (31,)
    assert oracle.tilt[0] == stay.tilt[0] and oracle.pan[0] == stay.pan[0]  # the same protocol starts
    assert oracle.steady_tilt == 0.0 and oracle.steady_pan <= 12.5  # grid half-step + one turn behind
    assert stay.steady_pan > 2 * oracle.steady_pan
    rates = track(StayAgent(continuous=True), "random_walk", 3.0, **kwargs)
    assert np.isfinite(rates.pan).all() and rates.steady_pan > oracle.steady_pan

    png = plot_tracking([oracle, stay, rates], tmp_path / "t.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(write_tracking_csv([oracle, stay], tmp_path / "t.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 31 and rows[0]["agent"] == "oracle" and float(rows[-1]["abs_pan"]) == pytest.approx(
        stay.pan[-1], abs=1e-4)


def test_track_command(synthetic_faces, cache_dir, tmp_path):
    out = tmp_path / "track.png"
    res = subprocess.run([sys.executable, "-m", "mjfrontal.cli", "track", "--agent", "oracle", "--dataset", "synthetic",
                          "--cache-dir", str(cache_dir), "--backend", "lookup", "--episodes", "5", "--steps", "12",
                          "--head-speed", "2", "6", "--out", str(out)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    rows = [line for line in res.stdout.splitlines() if line.startswith("| oracle | turn |")]
    assert len(rows) == 2 and out.is_file() and out.with_suffix(".csv").is_file()


def test_a_moving_head_run_repeats(synthetic_faces):
    runs = [track(OracleAgent(), "random_walk", 4.0, episodes=6, steps=10, faces=synthetic_faces, backend="lookup")
            for _ in range(2)]
    assert np.array_equal(runs[0].pan, runs[1].pan) and np.array_equal(runs[0].tilt, runs[1].tilt)
