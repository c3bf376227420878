"""The agents shipped in models/ load and keep the numbers the README reports (the paper's protocol)."""
from pathlib import Path

import pytest

from mjfrontal.agents import make_agent
from mjfrontal.evaluation import evaluate

pytestmark = pytest.mark.usefixtures("one_thread")  # batch-1 inference: one thread is fastest

MODELS = Path(__file__).resolve().parents[1] / "models"

# file, data, backend, (train reward, tilt, pan), (test reward, tilt, pan)
SHIPPED = [
    ("dqn-default-hpid.safetensors", "hpid", "lookup", (16.97, 0.36, 0.33), (13.11, 5.91, 1.29)),
    ("dqn-paper-hpid.safetensors", "hpid", "lookup", (15.20, 3.27, 4.65), (8.43, 13.68, 3.30)),
    ("dqn-default-synthetic.safetensors", "synthetic", "lookup", (17.02, 0.12, 0.18), (13.51, 4.38, 1.71)),
    ("pose-hpid.safetensors", "hpid", "lookup", (15.45, 0.48, 3.51), (10.88, 6.75, 4.38)),
    ("pose-synthetic.safetensors", "synthetic", "lookup", (16.69, 0.48, 0.00), (16.15, 0.66, 1.17)),
    # trained on procedural heads alone (the sim-to-real set), scored on the real faces
    # rules 24-7 and 24-9: three members (seeds 7, 8, 9), greedy on the mirror average of their mean Q-value
    ("sim2real-dqn.safetensors", "hpid", "lookup", (7.73, 13.11, 9.81), (7.23, 8.88, 10.71)),
    # the same members before rule 24-9, not mirrored
    ("sim2real-dqn-v4.safetensors", "hpid", "lookup", (6.65, 12.30, 11.52), (6.57, 10.65, 11.16)),
    # the main job's model until rule 24-7 (rule 24-4, one run, seed 1) and its trunk
    ("sim2real-dqn-v3.safetensors", "hpid", "lookup", (7.79, 11.64, 9.90), (9.12, 10.71, 6.84)),
    ("sim2real-pose.safetensors", "hpid", "lookup", (6.68, 12.75, 8.43), (8.58, 9.99, 5.61)),
    # the main job's model and trunk before rule 24-4 calibrated the sim's frontal (no pitch)
    ("sim2real-dqn-v2.safetensors", "hpid", "lookup", (3.27, 23.10, 7.65), (3.80, 20.97, 6.03)),
    ("sim2real-pose-v3.safetensors", "hpid", "lookup", (3.57, 19.71, 9.18), (4.87, 16.98, 7.89)),
    # the main job's model and trunk before issue 27 pinned the versions and seeded the trunk by the run's seed
    ("sim2real-dqn-v1.safetensors", "hpid", "lookup", (4.33, 20.46, 6.27), (7.21, 12.36, 5.58)),
    ("sim2real-pose-v2.safetensors", "hpid", "lookup", (3.68, 20.46, 7.59), (5.67, 15.84, 4.68)),
    ("sim2real-pose-v1.safetensors", "hpid", "lookup", (6.61, 14.46, 6.51), (9.81, 7.38, 6.45)),
    # continuous agents, in the flown scene (the HPID billboard; the live 3D heads)
    ("ppo-hpid.safetensors", "hpid", "mujoco", (15.15, 3.34, 3.41), (12.23, 8.22, 5.06)),
    # (the v1 envs' live heads, at the level of detail HEAD_DETAIL; in full, v0, it flew 16.53 / 0.75 / 2.16 and
    # 15.10 / 3.62 / 2.50 on the CPU it was measured on)
    ("ppo-synthetic.safetensors", "synthetic", "mujoco", (16.36, 1.38, 2.23), (15.06, 3.72, 1.70)),
    # trained on the randomised live heads from sim2real-pose-v1's trunk (no real pixel), flown at the real billboard
    ("ppo-sim2real.safetensors", "hpid", "mujoco", (6.12, 18.67, 8.65), (4.71, 20.78, 7.69)),
]


@pytest.mark.parametrize("name, data, backend, train_row, test_row",
                         [pytest.param(*s, marks=pytest.mark.shared) if s[1] == "hpid" else s for s in SHIPPED],
                         ids=[s[0] for s in SHIPPED])  # the HPID rows read ../shared's faces
def test_shipped_agent_keeps_its_rows(name, data, backend, train_row, test_row, request):
    path = MODELS / name
    assert path.stat().st_size < 1_000_000
    faces = request.getfixturevalue("faces" if data == "hpid" else "synthetic_faces")
    agent = make_agent(str(path))
    # reward="reference" for every agent, as mjfrontal evaluate scores them (the rows the README quotes)
    train, test = evaluate(agent, faces=faces, backend=backend, progress=False, reward="reference",
                           continuous=getattr(agent, "continuous", False))
    # the flown scene's continuous poses: a renderer built for another CPU may round a pixel otherwise; the
    # live 3D heads more so (their rows were measured by llvmpipe on an AVX-512 EPYC; the full heads' rows,
    # measured on another CPU, came out 0.02-0.05 apart there, and an EPYC without AVX-512 flies
    # ppo-synthetic's test tilt 0.12 lower)
    tol = 0.0 if backend == "lookup" else 0.05 if data == "hpid" else 0.15
    for result, row in ((train, train_row), (test, test_row)):
        got = (result.mean_reward, result.mean_abs_tilt, result.mean_abs_pan)
        assert got == pytest.approx(row, abs=tol + 0.005), (result.split, got)



@pytest.mark.parametrize("name, train_mae, test_mae", [
    ("sim2real-pose.safetensors", (26.34, 14.53), (27.63, 13.34)),
    ("sim2real-pose-v3.safetensors", (18.03, 14.85), (15.84, 13.92)),
    ("sim2real-pose-v2.safetensors", (16.90, 13.29), (14.61, 12.68)),
    ("sim2real-pose-v1.safetensors", (19.45, 16.02), (18.85, 15.11)),
])
def test_sim2real_pose_regressor_reads_real_faces(faces, name, train_mae, test_mae):
    """Its mean abs error on every grid image of the real persons 1-10 and 11-15 (no real pixel in training)."""
    from mjfrontal.agents.pose import load_pose_net, pose_errors

    net = load_pose_net(MODELS / name)
    assert pose_errors(net, faces, tuple(range(20))) == pytest.approx(train_mae, abs=0.005)
    assert pose_errors(net, faces, tuple(range(20, 30))) == pytest.approx(test_mae, abs=0.005)
