"""The type check of .ci/run from pytest: mypy on mjfrontal/envs, agents and training, as [tool.mypy] in
pyproject.toml configures it, passes. Without mypy (the test extra) it skips, and fails under CI=true."""
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_mypy_passes():
    if importlib.util.find_spec("mypy") is None:
        reason = "mypy is not installed (pip install -c constraints.txt -e '.[test]')"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(reason + "; CI=true requires it")
        pytest.skip(reason)
    done = subprocess.run([sys.executable, "-m", "mypy"], cwd=REPO, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-5000:] + done.stderr[-2000:]
