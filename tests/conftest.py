"""Shared fixtures. Data from ../shared (the real HPID, the authors' weights) is found beside the repo.

Without ../shared a test that needs it is skipped on a user's machine, and fails under CI=true.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("MJFRONTAL_SHARED", REPO.parent / "shared"))


def _need(path: Path, what: str) -> Path:
    if path.exists():
        return path
    reason = f"{what} not found at {path} (set MJFRONTAL_SHARED to the folder holding hpid/ and reference/)"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(reason + "; CI=true requires it")
    pytest.skip(reason)


@pytest.fixture(scope="session")
def hpid_path() -> Path:
    return _need(SHARED / "hpid", "the real HPID")


@pytest.fixture(scope="session")
def reference_model() -> Path:
    return _need(SHARED / "reference" / "final.model", "the authors' final.model")


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="session")
def faces(hpid_path, cache_dir):
    from mjfrontal.data import load_hpid

    return load_hpid(hpid_path, cache_dir=cache_dir, progress=False)


@pytest.fixture(scope="session")
def synthetic_faces(cache_dir):
    """The built-in procedural heads, exactly as a fresh machine builds them (rendered once per session)."""
    from mjfrontal.data import load_faces

    return load_faces(dataset="synthetic", cache_dir=cache_dir, progress=False)


@pytest.fixture
def one_thread():
    """One torch thread: on a shared CPU a second one can stall every op (see DQNConfig.torch_threads)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
