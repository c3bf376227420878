"""The wheel holds what the package reads at run time: every subpackage, the scene template and the kernel
sources (a wheel without assets/scene.xml failed on its first ``gym.make``)."""
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_wheel_holds_every_package_and_the_files_read_at_run_time(tmp_path):
    # built from a copy, so the checkout gets no build/ folder and concurrent runs do not share one
    src = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in ("mjfrontal", "assets"):
        shutil.copytree(REPO / name, src / name, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                             "-w", str(tmp_path / "dist"), str(src)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]
    (wheel,) = (tmp_path / "dist").glob("mjfrontal-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())

    assert {"mjfrontal/assets/scene.xml", "mjfrontal/accel/block.cpp", "mjfrontal/accel/update.cpp",
            "mjfrontal/sim/flight.c"} <= names
    packages = {str(p.parent.relative_to(REPO)) for p in (REPO / "mjfrontal").rglob("__init__.py")}
    missing = sorted(p for p in packages if f"{p}/__init__.py" not in names)
    assert not missing, f"pyproject.toml's [tool.setuptools] packages lacks {missing}"
    assert not any(n.startswith(("tests/", "models/", "assets/")) for n in names)
