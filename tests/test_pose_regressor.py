"""The Pose Regressor baseline: it learns, it saves without pickle, its controller runs the protocol."""
import numpy as np
import pytest

from mjfrontal.agents import make_agent
from mjfrontal.agents.pose import PoseConfig, load_pose_net, pose_errors, predict, save_pose_net, train_pose_regressor
from mjfrontal.evaluation import evaluate

pytestmark = pytest.mark.usefixtures("one_thread")  # batch-1 inference: one thread is fastest


@pytest.fixture(scope="module")
def small_net(synthetic_faces):
    return train_pose_regressor(synthetic_faces, tuple(range(8)), PoseConfig(epochs=15, seed=1), progress=False)


def test_it_learns_the_pose(small_net, synthetic_faces):
    tilt, pan = pose_errors(small_net, synthetic_faces, tuple(range(8)))
    # predicting frontal everywhere errs by 28.5 deg of tilt and 46.2 deg of pan on this grid
    assert tilt < 0.6 * 28.5 and pan < 0.5 * 46.2, (tilt, pan)


def test_training_is_deterministic(synthetic_faces):
    cfg = PoseConfig(epochs=1, seed=3)
    a = train_pose_regressor(synthetic_faces, (0, 1), cfg, progress=False)
    b = train_pose_regressor(synthetic_faces, (0, 1), cfg, progress=False)
    x = np.asarray(synthetic_faces.grid[5, :, :].reshape(-1, 64, 64, 3))
    np.testing.assert_array_equal(predict(a, x), predict(b, x))


def test_save_load_and_controller(small_net, synthetic_faces, tmp_path):
    path = save_pose_net(small_net, tmp_path / "pose.safetensors", data="synthetic")
    x = np.asarray(synthetic_faces.grid[1].reshape(-1, 64, 64, 3))
    np.testing.assert_array_equal(predict(load_pose_net(path), x), predict(small_net, x))
    agent = make_agent(str(path))
    train, = evaluate(agent, splits=("train",), episodes=40, faces=synthetic_faces, backend="lookup", progress=False)
    assert train.mean_abs_tilt < train.start_abs_tilt and train.mean_abs_pan < train.start_abs_pan
    (tmp_path / "junk.safetensors").write_bytes(b"junk")
    with pytest.raises(ValueError, match="junk.safetensors: not a readable safetensors file"):
        load_pose_net(tmp_path / "junk.safetensors")


def test_controller_aims_at_a_non_frontal_target(small_net, synthetic_faces, tmp_path):
    """Conditioned on a target, the same regressor flies to that shot instead of the frontal one."""
    path = save_pose_net(small_net, tmp_path / "pose.safetensors", data="synthetic")
    target = (30.0, -45.0)
    aimed, = evaluate(make_agent(str(path), target), splits=("train",), episodes=40, faces=synthetic_faces,
                      backend="lookup", target=target, progress=False)
    frontal, = evaluate(make_agent(str(path)), splits=("train",), episodes=40, faces=synthetic_faces, backend="lookup",
                        target=target, progress=False)  # scored against the target, flown to frontal
    assert aimed.mean_abs_tilt < 0.5 * aimed.start_abs_tilt and aimed.mean_abs_pan < 0.5 * aimed.start_abs_pan
    assert aimed.mean_abs_pan < 15.0 < frontal.mean_abs_pan - 20.0
