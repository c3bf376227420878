"""The exam stays closed: the development tools print the real persons 1-10 only, and 11-15 with an explicit
--reveal-test. The procedural heads' HPID-layout export stands in for the real HPID here."""
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _probe(synthetic_hpid, cache_dir, *extra):
    env = {**os.environ, "MJFRONTAL_CACHE": str(cache_dir), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    cmd = [sys.executable, str(ROOT / "training" / "sim2real_pose_probe.py"), "--hpid", str(synthetic_hpid),
           "--seeds", "0", "--epochs", "1", *extra]
    result = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
    assert result.returncode == 0, result.stderr[-2000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_the_probe_prints_no_exam_row_without_the_flag(synthetic_hpid, cache_dir):
    row = _probe(synthetic_hpid, cache_dir)
    assert "real_persons_1_10" in row and not any("11" in key for key in row)
    revealed = _probe(synthetic_hpid, cache_dir, "--reveal-test")
    assert len(revealed["real_persons_11_15"]) == 2
    assert revealed["real_persons_1_10"] == row["real_persons_1_10"]  # the same fit: the flag only adds the row
