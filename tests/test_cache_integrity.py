"""Damage to any file of a cache folder is found on load (sizes and checksums recorded when it was written), and
the folder is built again in its place: the decoded-array entries, the synthetic export, the compiled kernels."""
import ctypes
import json
import multiprocessing
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjfrontal.accel import cpp_update, kernels
from mjfrontal.data.cache import CacheDamaged, check, load_entry, load_or_build, seal, write_entry

ARRAYS = {"crops": np.arange(4000, dtype=np.uint8).reshape(10, 20, 20) % 251,
          "views": np.linspace(0, 1, 3000, dtype=np.float32).reshape(30, 100)}


def _flip_middle(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _garbage_header(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[:16] = b"not a numpy file"  # np.load alone would blame pickled data
    path.write_bytes(bytes(data))


DAMAGE = {  # what is done to which file, and the file the error must name
    "flipped byte": (lambda e: _flip_middle(e / "crops.npy"), "crops.npy"),
    "truncated": (lambda e: _truncate(e / "views.npy"), "views.npy"),
    "empty": (lambda e: (e / "crops.npy").write_bytes(b""), "crops.npy"),
    "deleted array": (lambda e: (e / "views.npy").unlink(), "views.npy"),
    "garbage meta.json": (lambda e: (e / "meta.json").write_text("{not json"), "meta.json"),
    "garbage .npy header": (lambda e: _garbage_header(e / "crops.npy"), "crops.npy"),
    "deleted meta.json": (lambda e: (e / "meta.json").unlink(), "meta.json"),
    "added file": (lambda e: (e / "extra.npy").write_bytes(b"x"), "extra.npy"),
}


def _build(calls: list):
    def build():
        calls.append(1)
        return {k: v.copy() for k, v in ARRAYS.items()}, {"n": 10}
    return build


@pytest.mark.parametrize("damage", DAMAGE, ids=list(DAMAGE))
def test_damage_is_named_on_load_and_the_entry_rebuilt(tmp_path, damage):
    entry = tmp_path / "key"
    write_entry(entry, ARRAYS, {"n": 10})
    hurt, named = DAMAGE[damage]
    hurt(entry)

    with pytest.raises(CacheDamaged, match=re.escape(str(entry / named))):
        load_entry(entry, tuple(ARRAYS))
    calls = []
    with pytest.warns(RuntimeWarning, match="rebuilding a damaged cache entry"):
        arrays, meta = load_or_build(entry, tuple(ARRAYS), _build(calls))
    assert calls == [1] and meta == {"n": 10}
    for name, want in ARRAYS.items():
        np.testing.assert_array_equal(arrays[name], want)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["key"], "the damaged folder is gone, nothing left over"
    # the rebuilt entry is sound: loaded again without building
    assert load_or_build(entry, tuple(ARRAYS), _build(calls))[1] == {"n": 10} and calls == [1]


def test_an_entry_of_the_older_format_is_rebuilt(tmp_path):
    entry = tmp_path / "key"
    entry.mkdir()
    for name, array in ARRAYS.items():
        np.save(entry / f"{name}.npy", array)
    (entry / "meta.json").write_text(json.dumps({"n": 10}))  # what the cache wrote before checksums
    with pytest.raises(CacheDamaged, match="meta.json: not a cache record"):
        load_entry(entry, tuple(ARRAYS))
    with pytest.warns(RuntimeWarning):
        arrays, _ = load_or_build(entry, tuple(ARRAYS), _build([]))
    np.testing.assert_array_equal(arrays["views"], ARRAYS["views"])


def test_a_file_where_the_folder_should_be_is_replaced(tmp_path):
    (tmp_path / "key").write_text("not a folder")
    with pytest.warns(RuntimeWarning, match="not a cache folder"):
        arrays, _ = load_or_build(tmp_path / "key", tuple(ARRAYS), _build([]))
    np.testing.assert_array_equal(arrays["crops"], ARRAYS["crops"])


def _concurrent_builder(entry: str, barrier, results) -> None:
    def build():
        barrier.wait(timeout=60)  # both are building when either writes
        return {k: v.copy() for k, v in ARRAYS.items()}, {"n": 10}

    arrays, meta = load_or_build(Path(entry), tuple(ARRAYS), build)
    results.put(all(np.array_equal(arrays[k], v) for k, v in ARRAYS.items()) and meta == {"n": 10})


@pytest.mark.parametrize("start", ["missing", "damaged"])
def test_two_concurrent_builders_of_one_key_both_succeed(tmp_path, start):
    entry = tmp_path / "key"
    if start == "damaged":  # both find it damaged and replace it: one install wins, the other keeps it
        write_entry(entry, ARRAYS, {"n": 10})
        (entry / "meta.json").unlink()
    ctx = multiprocessing.get_context("fork")
    barrier, results = ctx.Barrier(2), ctx.Queue()
    procs = [ctx.Process(target=_concurrent_builder, args=(str(entry), barrier, results)) for _ in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=120)
    assert [p.exitcode for p in procs] == [0, 0]
    assert [results.get(timeout=5), results.get(timeout=5)] == [True, True]
    assert check(entry) == {"n": 10}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["key"]


def test_a_damaged_hpid_entry_is_rebuilt_to_the_same_faces(hpid_path, tmp_path):
    from mjfrontal.data import load_hpid

    small = tmp_path / "hpid"
    shutil.copytree(hpid_path / "Person01", small / "Person01")
    cache = tmp_path / "cache"
    first = load_hpid(small, cache_dir=cache, progress=False)
    crops = np.array(first.crops)
    (entry,) = cache.glob("hpid-*")
    _flip_middle(entry / "crops.npy")
    with pytest.warns(RuntimeWarning, match="crops.npy"):
        again = load_hpid(small, cache_dir=cache, progress=False)
    np.testing.assert_array_equal(again.crops, crops)


def test_a_damaged_synthetic_export_is_rendered_again(tmp_path):
    from mjfrontal.data.synthetic.dataset import load_synthetic

    first = load_synthetic(persons=2, cache_dir=tmp_path, progress=False)
    crops = np.array(first.crops)
    (export,) = [p for p in tmp_path.iterdir() if p.name.startswith("synthetic-")]
    jpg = next((export / "Person02").glob("person021??+0+0.jpg"))
    _flip_middle(jpg)  # still a decodable JPEG: without the check its crop would silently change
    with pytest.warns(RuntimeWarning, match=re.escape(jpg.name)):
        again = load_synthetic(persons=2, cache_dir=tmp_path, progress=False)
    np.testing.assert_array_equal(again.crops, crops)
    assert check(export)["persons"] == 2


def _need(built: bool, what: str) -> None:
    """Without a compiler a user skips the kernel tests; CI has one, so there a failed build fails them."""
    if not built and os.environ.get("CI") != "true":
        pytest.skip(f"{what} did not build here")


def _cached_copy(folder: Path, cache: Path) -> Path:
    """A copy of a sound kernel folder of the default cache in ``cache``, where a build finds it."""
    assert check(folder) is not None
    return Path(shutil.copytree(folder, cache / "kernels" / folder.name))


@pytest.mark.parametrize("damage", ["flipped byte", "truncated"])
def test_a_damaged_kernel_library_is_built_again(tmp_path, damage):
    _need(kernels.available(), "the fused kernels")
    lib = _cached_copy(kernels.build().parent, tmp_path) / kernels.LIBRARY
    assert kernels.build(cache_dir=tmp_path) == lib and check(lib.parent)["flags"] == kernels.FLAGS
    (_flip_middle if damage == "flipped byte" else _truncate)(lib)
    with pytest.warns(RuntimeWarning, match="block.so"):
        rebuilt = kernels.build(cache_dir=tmp_path)
    assert rebuilt == lib and check(lib.parent) is not None
    assert ctypes.CDLL(str(rebuilt)).mjf_abi_version() == kernels.ABI_VERSION


PLANTED = {
    # a foreign library: none of the kernels' symbols; its constructor marks that it was loaded
    "foreign": ("#include <stdio.h>\n#include <stdlib.h>\n"
                "__attribute__((constructor)) static void planted(void) {\n"
                "  FILE* f = fopen(getenv(\"PLANTED_MARK\"), \"w\"); if (f) fclose(f); }\n"
                "int foreign(void) { return 1; }\n",
                "is not mjfrontal's kernel library: missing mjf_abi_version"),
    # the kernels and one more entry point
    "extra": (None, "is not mjfrontal's kernel library: unexpected mjf_planted"),
    # the kernels of another ABI version
    "abi": (None, f"has kernel ABI 7, expected {kernels.ABI_VERSION}"),
}


def _plant(kind: str, lib: Path) -> None:
    """Replace ``lib`` by a library of ``kind`` (PLANTED), built here, and seal its folder again, as a hostile
    hand would: the size and SHA-256 in meta.json are the planted file's."""
    source, _ = PLANTED[kind]
    if source is None:
        source = kernels.SOURCE.read_text()
        source = (source.replace("int mjf_abi_version() { return 8; }", "int mjf_abi_version() { return 7; }")
                  if kind == "abi" else source + '\nextern "C" int mjf_planted() { return 0; }\n')
    src = lib.parent.parent / f"planted-{kind}.cpp"
    src.write_text(source)
    subprocess.run([shutil.which("g++") or "c++", "-O0", "-shared", "-fPIC", "-std=c++17", "-w", str(src), "-o",
                    str(lib)], check=True, capture_output=True)
    src.unlink()
    seal(lib.parent, json.loads((lib.parent / "meta.json").read_text())["meta"])
    assert check(lib.parent) is not None  # the cache itself finds nothing wrong


@pytest.mark.parametrize("kind", sorted(PLANTED))
def test_a_planted_kernel_library_falls_back_to_torch(tmp_path, kind):
    """Its symbols are read before it is loaded: a foreign or planted library is refused in one warning, and
    everything runs on torch's modules (the flag's default turns the fused path off; no AttributeError)."""
    _need(kernels.available(), "the fused kernels")
    assert "return 8;" in kernels.SOURCE.read_text() and kernels.ABI_VERSION == 8
    lib = _cached_copy(kernels.build().parent, tmp_path) / kernels.LIBRARY
    _plant(kind, lib)
    code = ("import warnings\nwarnings.simplefilter('always')\n"
            "from mjfrontal import accel\nfrom mjfrontal.training import get_preset\n"
            "assert not accel.kernels_available() and not accel.kernels_available()\n"
            "assert get_preset('paper').resolved().fused is False\n")
    env = {**os.environ, "MJFRONTAL_CACHE": str(tmp_path), "PLANTED_MARK": str(tmp_path / "loaded")}
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr[-3000:]
    warned = [line for line in result.stderr.splitlines() if "RuntimeWarning" in line]
    assert len(warned) == 1 and str(lib) in warned[0] and PLANTED[kind][1] in warned[0], result.stderr
    assert warned[0].endswith("; using torch's modules instead")
    assert not (tmp_path / "loaded").exists(), "the foreign library was loaded before it was checked"


def test_the_built_library_exports_exactly_the_kernels():
    _need(kernels.available(), "the fused kernels")
    found = {s for s in kernels.exported_symbols(kernels.build()) if s.startswith("mjf_")}
    assert found == kernels.EXPORTS


def test_a_failed_build_is_remembered_once_per_process():
    calls = []

    @kernels.once
    def failing():
        calls.append(1)
        raise kernels.KernelBuildError("no compiler here")

    for _ in range(3):
        assert not failing.ok()
        with pytest.raises(kernels.KernelBuildError, match="no compiler here"):
            failing()
    assert calls == [1]


def test_a_missing_compiler_is_reported_not_retried(tmp_path):
    """In a fresh process with no compiler: available() is False every time, and the kernel cache is untouched."""
    code = ("from mjfrontal.accel import kernels\n"
            "assert [kernels.available() for _ in range(3)] == [False] * 3\n"
            "try:\n    kernels._library()\nexcept kernels.KernelBuildError as e:\n    print(e)\n")
    env = {**os.environ, "CXX": str(tmp_path / "no-such-compiler"), "MJFRONTAL_CACHE": str(tmp_path / "cache")}
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "no-such-compiler" in result.stdout
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").rglob("*.so"))


def test_a_damaged_native_update_is_built_again(tmp_path):
    _need(cpp_update.available(), "the C++ update (a torch extension)")
    lib = _cached_copy(cpp_update.build_dir(), tmp_path) / cpp_update.LIBRARY
    _flip_middle(lib)
    code = "from mjfrontal.accel import cpp_update\nassert cpp_update.available()\n"
    result = subprocess.run([sys.executable, "-W", "always", "-c", code], capture_output=True, text=True, check=False,
                            env={**os.environ, "MJFRONTAL_CACHE": str(tmp_path)})
    assert result.returncode == 0, result.stderr[-2000:]
    assert "rebuilding a damaged cache entry" in result.stderr and cpp_update.LIBRARY in result.stderr
    assert check(lib.parent) is not None
