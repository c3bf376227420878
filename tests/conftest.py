"""Shared fixtures. Data from ../shared (the real HPID, the authors' weights) is found beside the repo.

Without ../shared a test that needs it is skipped on a user's machine, and fails under CI=true. Every test
that needs some faces but not the real ones runs on the built-in procedural heads: ``synthetic_faces`` (live
3D heads in the mujoco backend), ``billboard_faces`` (the same crops on the billboard, as the HPID is shown)
or ``synthetic_hpid`` (their HPID-layout folder, where a test needs a folder or a command line).
"""
from __future__ import annotations

import ctypes.util
import dataclasses
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("MJFRONTAL_SHARED", REPO.parent / "shared"))
CI = os.environ.get("CI", "").lower() == "true"


def _require(found: bool, reason: str) -> None:
    """Go on if ``found``; else skip on a user's machine, fail under CI=true."""
    if found:
        return
    if CI:
        pytest.fail(reason + "; CI=true requires it")
    pytest.skip(reason)


def _need(path: Path, what: str) -> Path:
    _require(path.exists(), f"{what} not found at {path} (set MJFRONTAL_SHARED to the folder holding hpid/ and "
                            "reference/)")
    return path


# the fixtures that read ../shared; a test that uses one (directly, through another fixture, or by the name given
# as a parameter to request.getfixturevalue) is marked `shared` (one that picks it otherwise marks itself)
# (a module's own fixture of the same name, as test_sim_render's faces, is marked too: harmless, it passes)
SHARED_FIXTURES = {"hpid_path", "reference_model", "faces"}


def pytest_collection_modifyitems(items) -> None:
    """Mark ``shared`` every test that needs ../shared: .ci/run runs ``-m shared`` once more with
    MJFRONTAL_SHARED pointing nowhere and CI unset, where each must skip with its reason, not fail."""
    for item in items:
        params = getattr(getattr(item, "callspec", None), "params", {})
        named = {v for v in params.values() if isinstance(v, str)}
        if SHARED_FIXTURES & (set(item.fixturenames) | named):
            item.add_marker(pytest.mark.shared)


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
    """The real HPID: only for tests that assert its numbers (Table II, the shipped HPID agents) or its files."""
    from mjfrontal.data import load_hpid

    return load_hpid(hpid_path, cache_dir=cache_dir, progress=False)


@pytest.fixture(scope="session")
def synthetic_faces(cache_dir):
    """The built-in procedural heads, exactly as a fresh machine builds them (rendered once per session)."""
    from mjfrontal.data import load_faces

    return load_faces(dataset="synthetic", cache_dir=cache_dir, progress=False)


@pytest.fixture(scope="session")
def billboard_faces(synthetic_faces):
    """The procedural heads' exported crops without their 3D heads: the mujoco backend shows them on the
    billboard, as it shows the HPID, so a flown observation must equal the crop of its grid pose."""
    return dataclasses.replace(synthetic_faces, heads=None)


@pytest.fixture(scope="session")
def synthetic_hpid(synthetic_faces, cache_dir) -> Path:
    """The HPID-layout folder (Person01..Person15, .jpg + .txt) that ``synthetic_faces`` was read from; read by
    ``load_hpid`` or ``--hpid`` it gives ``billboard_faces``."""
    from mjfrontal.data.synthetic.dataset import PERSONS, SEED, VERSION

    folder = cache_dir / f"synthetic-v{VERSION}-p{PERSONS}-s{SEED}"  # load_synthetic's folder for the default
    assert (folder / f"Person{PERSONS:02d}").is_dir(), f"no procedural-heads export at {folder}"
    return folder


@pytest.fixture(scope="session")
def need_osmesa() -> None:
    """MuJoCo's OSMesa backend needs libOSMesa (apt install libosmesa6), which CI installs."""
    _require(ctypes.util.find_library("OSMesa") is not None,
             "libOSMesa not installed (apt install libosmesa6)")


@pytest.fixture
def one_thread():
    """One torch thread: on a shared CPU a second one can stall every op (see DQNConfig.torch_threads)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
