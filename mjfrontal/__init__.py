"""mjfrontal: simulator, agents and benchmark for frontal-view person shooting with drones.

Re-implements Passalis & Tefas, "Deep Reinforcement Learning for Frontal View Person Shooting using Drones",
EAIS 2018, on a MuJoCo-flown quadrotor. Importing the package registers the ``mjfrontal/`` Gymnasium ids.
"""
import os

# MuJoCo picks its OpenGL platform when it is first imported: default to headless EGL before anything does,
# and Mesa's software rasteriser to drawing on the calling thread (for 64 x 64 frames its worker threads cost
# more than they save: docs/benchmarks.md, "Rendering threads"). Every submodule import runs this first.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "0")

from . import envs  # noqa: E402,F401  (registers the env ids)

__version__ = "0.1.0"
