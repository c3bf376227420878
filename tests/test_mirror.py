"""The mirror average (rule 24-9): Q-values of a mirrored frame are those of the frame, left and right swapped."""
from pathlib import Path

import numpy as np
import pytest
import torch

from mjfrontal.agents import make_agent
from mjfrontal.agents.mirror import MIRRORED_ACTIONS, MirrorAverage
from mjfrontal.envs.frontal_shot import ACTIONS

pytestmark = pytest.mark.usefixtures("one_thread")
MODELS = Path(__file__).resolve().parents[1] / "models"


def test_each_action_mirrors_to_the_opposite_pan_step():
    names = [ACTIONS[j][0] for j in MIRRORED_ACTIONS]
    assert names == ["stay", "up", "down", "right", "left"]
    assert all(MIRRORED_ACTIONS[j] == i for i, j in enumerate(MIRRORED_ACTIONS))


@pytest.mark.parametrize("model", ["sim2real-dqn.safetensors", "dqn-default-synthetic.safetensors"])
def test_the_mirror_average_is_mirror_symmetric_where_the_network_is_not(model, synthetic_faces):
    agent = make_agent(str(MODELS / model))
    frames = agent.preprocess(torch.from_numpy(np.asarray(synthetic_faces.grid[:2].reshape(-1, 64, 64, 3))))
    swap = list(MIRRORED_ACTIONS)
    mirrored = MirrorAverage(agent.net).eval()
    with torch.inference_mode():
        plain_gap = (agent.net(frames.flip(-1))[:, swap] - agent.net(frames)).abs().max()
        q, q_flipped = mirrored(frames), mirrored(frames.flip(-1))
    torch.testing.assert_close(q_flipped[:, swap], q, rtol=1e-5, atol=1e-5)
    assert plain_gap > 1e-2  # the trained network alone is not: the average changes what it does
    halves = 0.5 * (agent.net(frames) + agent.net(frames.flip(-1))[:, swap])
    torch.testing.assert_close(q, halves.detach(), rtol=1e-5, atol=1e-5)
