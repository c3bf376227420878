"""The flight's control loop compiled: ``flight.c`` (reference, controller, mixer and physics steps of a whole
move or rate command in one call), built on first use with the machine's C compiler against the headers and
``libmujoco`` that the ``mujoco`` wheel ships, and loaded with ctypes.

The library is built once per source, flags, compiler (and its version) and MuJoCo into the cache folder
(``$MJFRONTAL_CACHE/kernels/flight-*``), its checksum recorded and checked before each load. It runs on the
pointers of the very ``MjModel``/``MjData`` the Python bindings hold (``_address``), in the process's one copy
of ``libmujoco`` (the wheel's soname, already loaded by ``import mujoco``). :class:`~.flight.Flight` falls back
to the Python controller, the reference that the compiled loop is held to, when it does not build, saying so
once per process.

The call releases the GIL (ctypes). A MuJoCo *error* inside it (``mju_error``, which the bindings turn into a
Python exception around their own calls) reaches MuJoCo's default handler instead, which prints it and exits
the process; ``mj_step`` raises none for this model in normal operation: its troubles (instability, a full
arena) are warnings, counted in the flight's metrics as the Python loop counts them.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import threading
import warnings
from pathlib import Path

import mujoco

from ..data.cache import cache_root, ensure

SOURCE = Path(__file__).with_name("flight.c")
LIBRARY = "flight.so"
# No -ffast-math and no contraction into FMAs: every operation rounds as Python's does.
FLAGS = ["-O2", "-std=c11", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math"]
ABI_VERSION = 1


class FlightBuildError(RuntimeError):
    """The compiled flight did not build or load here (the compiler's or loader's error in the message)."""


class _Config(ctypes.Structure):
    _fields_ = [(name, ctypes.c_double) for name in
                ("kp", "kv", "m", "g", "jx", "jy", "jz", "kr0", "kr1", "kr2", "kw0", "kw1", "kw2", "half_rate",
                 "rate")] + [("mix", ctypes.c_double * 16)] + [
                (name, ctypes.c_double) for name in ("top", "yaw_gain")] + [("center", ctypes.c_double * 3)] + [
                (name, ctypes.c_double) for name in ("radius", "dt", "tol2", "vtol2", "substeps")]


class _Axis(ctypes.Structure):
    _fields_ = [(name, ctypes.c_double) for name in
                ("lo", "hi", "acc", "jerk_step", "dt", "gain", "angle", "rate", "accel")]


class _Flight(ctypes.Structure):
    _fields_ = ([(name, ctypes.c_double) for name in ("mode", "e0", "a0", "r0", "de", "da", "dr", "duration")]
                + [("goal", ctypes.c_double * 3)]
                + [(name, ctypes.c_double) for name in ("tilt_cmd", "pan_cmd", "yaw", "rate_radius")]
                + [("tilt", _Axis), ("pan", _Axis), ("rate_ff", ctypes.c_double * 3)]
                + [(name, ctypes.c_double) for name in
                   ("ticks", "settled", "max_dev", "max_err2", "impulse", "max_thrust", "collided", "warnings",
                    "finite")])


def mujoco_paths() -> tuple[Path, Path]:
    """The ``mujoco`` package's ``include`` folder and its ``libmujoco.so.<version>``."""
    root = Path(mujoco.__file__).parent
    include = root / "include"
    libraries = sorted(root.glob("libmujoco.so*")) or sorted(root.glob("libmujoco*.dylib"))
    if not (include / "mujoco" / "mujoco.h").is_file() or not libraries:
        raise FlightBuildError(f"the mujoco package at {root} ships no headers (include/mujoco/mujoco.h) or no "
                               "libmujoco to link against")
    return include, max(libraries, key=lambda p: len(p.name))  # the versioned name: the soname


def _compiler() -> tuple[str, str]:
    """The C compiler ($CC, else cc, gcc or clang) and its ``--version`` output."""
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if compiler is None:
        raise FlightBuildError("no C compiler found (set $CC, or install gcc)")
    try:
        result = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=60, check=False)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise FlightBuildError(f"cannot run the C compiler {compiler!r}: {e}") from e
    if result.returncode != 0:
        raise FlightBuildError(f"{compiler} --version failed: {result.stderr.strip()[-500:]}")
    return compiler, result.stdout


def build(cache_dir: str | os.PathLike | None = None) -> Path:
    """Compile ``flight.c`` (or find it compiled in the cache) and return the library's path."""
    compiler, version = _compiler()
    include, libmujoco = mujoco_paths()
    key = hashlib.sha256(b"\0".join([SOURCE.read_bytes(), compiler.encode(), version.encode(),
                                     " ".join(FLAGS).encode(), mujoco.__version__.encode(), str(libmujoco).encode(),
                                     (include / "mujoco" / "mjdata.h").read_bytes()])).hexdigest()[:16]
    folder = cache_root(cache_dir) / "kernels" / f"flight-{key}"

    def compile_into(tmp: Path) -> dict:
        command = [compiler, *FLAGS, f"-I{include}", str(SOURCE), str(libmujoco), f"-Wl,-rpath,{libmujoco.parent}",
                   "-lm", "-o", str(tmp / LIBRARY)]
        try:
            result = subprocess.run(command, capture_output=True, text=True, check=False)
        except OSError as e:
            raise FlightBuildError(f"cannot run the C compiler {compiler!r}: {e}") from e
        if result.returncode != 0:
            raise FlightBuildError(f"{compiler} failed on {SOURCE}: {result.stderr.strip()[-2000:]}")
        return {"compiler": compiler, "version": (version.strip().splitlines() or [""])[0], "flags": FLAGS,
                "mujoco": mujoco.__version__}

    ensure(folder, compile_into, expect=(LIBRARY,))
    return folder / LIBRARY


def _load() -> ctypes.CDLL:
    lib = ctypes.CDLL(str(build()))
    if lib.mjf_flight_abi() != ABI_VERSION:
        raise FlightBuildError(f"compiled flight ABI {lib.mjf_flight_abi()} != {ABI_VERSION}")
    if lib.mjf_flight_sizes() != ctypes.sizeof(_Config) * 1000 + ctypes.sizeof(_Flight):
        raise FlightBuildError("compiled flight: its structs do not match native.py's")
    if lib.mjf_library_version() != lib.mjf_header_version():
        raise FlightBuildError(f"compiled flight: libmujoco {lib.mjf_library_version()} against headers "
                               f"{lib.mjf_header_version()}")
    lib.mjf_mj_step_address.restype = ctypes.c_void_p
    bindings = ctypes.cast(ctypes.CDLL(str(mujoco_paths()[1])).mj_step, ctypes.c_void_p).value
    if lib.mjf_mj_step_address() != bindings:
        raise FlightBuildError("compiled flight: it loaded another copy of libmujoco than the bindings'")
    lib.mjf_fly.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(_Config), ctypes.POINTER(_Flight),
                            ctypes.c_int]
    lib.mjf_fly.restype = None
    lib.mjf_check.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                              ctypes.c_void_p]
    return lib


_lock = threading.Lock()
_outcome: tuple | None = None  # (library, None) or (None, the error): built or failed once per process
_warned = False


def library() -> ctypes.CDLL:
    """The loaded library, built on the first call; a :class:`FlightBuildError` (the same each call) when it
    did not build."""
    global _outcome
    if _outcome is None:
        with _lock:
            if _outcome is None:
                try:
                    _outcome = (_load(), None)
                except (FlightBuildError, OSError) as e:
                    _outcome = (None, e)
    lib, error = _outcome
    if error is not None:
        raise FlightBuildError(str(error)) from error
    return lib


def available() -> bool:
    """The compiled flight built and loaded here (tried once per process)."""
    try:
        library()
    except FlightBuildError:
        return False
    return True


def note_fallback(reason: str | None = None) -> None:
    """Say once per process, in one line, that flights run on the Python controller and why (``reason``, else
    why the library did not build)."""
    global _warned
    if not _warned:
        _warned = True
        if reason is None:
            reason = str(_outcome[1]) if _outcome and _outcome[1] else "not built"
        reason = (reason.strip().splitlines() or ["unknown"])[0]
        warnings.warn(f"mjfrontal: the compiled flight did not build ({reason}); flying with the Python "
                      "controller (the same flights, slower)", RuntimeWarning, stacklevel=4)
