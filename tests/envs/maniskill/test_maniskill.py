"""ManiSkill 3 (SIMPLER-style): `--env.type=maniskill3` with the Bridge/fractal layouts, the recorder of
ManiSkill's motion-planning solutions, and detach trained on its demos by `lerobot-train` and evaluated by
`lerobot-eval`.

The whole module is the `maniskill` group: it runs where the set-up found a working Vulkan renderer
(conftest.py).
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import SMALL_DETACH_OVERRIDES, run_cli as run

pytestmark = pytest.mark.maniskill
BIN = Path(sys.executable).parent
TASKS = ("PickCube-v1", "PushCube-v1", "StackCube-v1")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("maniskill")
    printed = run(
        BIN / "lerobot-hyper-maniskill-record",
        f"--env.task={','.join(TASKS)}",
        "--episodes_per_task=1",
        f"--dataset.root={out / 'data'}",
        "--dataset.repo_id=local/ms_test",
        "--seed=0",
    )
    return out / "data", printed


@pytest.mark.parametrize(
    "obs_format, key, shape, state_names",
    [
        ("bridge", "image_0", (256, 256, 3), ["x", "y", "z", "roll", "pitch", "yaw", "pad", "gripper"]),
        ("fractal", "image", (256, 320, 3), ["x", "y", "z", "rx", "ry", "rz", "rw", "gripper"]),
    ],
)
def test_env_observations_have_the_simpler_dataset_layout(obs_format, key, shape, state_names):
    from lerobot_hyper_envs.maniskill import ManiSkillEnvConfig
    from lerobot_hyper_envs.maniskill.formats import get_format

    assert list(get_format(obs_format).state_names) == state_names
    cfg = ManiSkillEnvConfig(task="PickCube-v1", obs_format=obs_format, episode_length=3)
    vec = cfg.build_vector_envs(n_envs=1)["PickCube-v1"][0]
    try:
        observation, _ = vec.reset(seed=0)
        assert (
            observation["pixels"][key].shape == (1, *shape) and observation["pixels"][key].dtype == np.uint8
        )
        state = observation["agent_pos"]
        assert state.shape == (1, 8)
        assert 0.0 <= state[0, 7] <= 1.0  # gripper opening
        assert vec.envs[0].task_description == "pick up the red cube and move it to the green goal"
        assert vec.call("_max_episode_steps") == (3,)  # what lerobot-eval's rollout loops over
        for _ in range(3):
            observation, _, terminated, truncated, _ = vec.step(np.zeros((1, 7), dtype=np.float32))
        assert truncated[0] or terminated[0]
    finally:
        vec.close()


PLANNER_ROUND_TRIP = """
import numpy as np
from mani_skill import PACKAGE_ASSET_DIR
from lerobot_hyper_envs.maniskill.mplib_numpy2 import restore_removed_copy_into_slot
restore_removed_copy_into_slot()
import mplib
urdf = f"{PACKAGE_ASSET_DIR}/robots/panda/panda_v2.urdf"
planner = mplib.Planner(urdf=urdf, srdf=urdf.replace(".urdf", ".srdf"), move_group="panda_hand_tcp")
rest = np.array([0.0, np.pi / 8, 0, -5 * np.pi / 8, 0, 3 * np.pi / 4, np.pi / 4, 0.04, 0.04])
planner.pinocchio_model.compute_forward_kinematics(rest)
pose = planner.pinocchio_model.get_link_pose(planner.link_name_2_idx["panda_hand_tcp"])
status, solutions = planner.IK(pose, rest + 0.1)
print(pose.tolist(), status)
"""


def test_motion_planner_builds_and_solves_ik_under_numpy_2():
    """mplib 0.1.1 segfaulted building its Planner under NumPy 2 (mplib_numpy2.py). A subprocess, so that a
    crash fails this test instead of killing pytest."""
    result = subprocess.run(
        [sys.executable, "-c", PLANNER_ROUND_TRIP], capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, f"rc={result.returncode}\n{result.stdout[-2000:]}\n{result.stderr[-3000:]}"
    pose, status = result.stdout.strip().splitlines()[-1].rsplit("] ", 1)
    position = np.array(json.loads(pose + "]"))[:3]
    assert np.allclose(
        position, [0.615, 0.0, 0.170], atol=5e-3
    )  # the Panda's TCP at its rest pose, hand down
    assert status == "Success"


def test_numpy_2_fix_refuses_to_run_after_mplib_was_imported():
    code = (
        "import mplib\nfrom lerobot_hyper_envs.maniskill.mplib_numpy2 import restore_removed_copy_into_slot\n"
        "restore_removed_copy_into_slot()"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert (
        result.returncode == 1
        and "mplib was imported before restore_removed_copy_into_slot()" in result.stderr
    )


def test_unknown_task_and_format_are_refused_with_the_valid_values():
    from lerobot_hyper_envs.maniskill import ManiSkillEnvConfig

    with pytest.raises(ValueError, match="unknown: \\['PickSphere-v9'\\].*PickCube-v1"):
        ManiSkillEnvConfig(task="PickSphere-v9")
    with pytest.raises(ValueError, match="--env.obs_format='bridge2': expected one of bridge, fractal"):
        ManiSkillEnvConfig(obs_format="bridge2")


def test_recorder_writes_bridge_layout_demos_of_the_motion_planner(recorded):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, printed = recorded
    info = json.loads((root / "meta" / "info.json").read_text())
    features = {
        k: v["shape"] for k, v in info["features"].items() if k.startswith("observation") or k == "action"
    }
    assert features == {"observation.images.image_0": [256, 256, 3], "observation.state": [8], "action": [7]}
    dataset = LeRobotDataset("local/ms_test", root=root)
    tasks = {dataset[int(i)]["task"] for i in dataset.meta.episodes["dataset_from_index"]}
    assert "pick up the red cube and move it to the green goal" in tasks
    assert "PickCube-v1" in printed and dataset.num_episodes >= 1
    actions = np.stack([dataset[i]["action"].numpy() for i in range(len(dataset))])
    assert np.abs(actions).max() <= 1.0 and np.abs(actions[:, :3]).max() > 0.01  # the arm moves


@pytest.mark.slow
def test_detach_trains_on_recorded_demos_and_runs_in_lerobot_eval(recorded, tmp_path):
    root, _ = recorded
    policy = [f"--policy.{k}={v}" for k, v in SMALL_DETACH_OVERRIDES.items()] + ["--policy.push_to_hub=false"]
    run(
        BIN / "lerobot-train",
        "--policy.type=detach",
        *policy,
        "--dataset.repo_id=local/ms_test",
        f"--dataset.root={root}",
        "--batch_size=4",
        "--steps=2",
        "--save_freq=2",
        "--num_workers=0",
        "--wandb.enable=false",
        f"--output_dir={tmp_path / 'train'}",
    )
    checkpoint = tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"
    run(
        BIN / "lerobot-eval",
        f"--policy.path={checkpoint}",
        "--env.type=maniskill3",
        "--env.task=PickCube-v1,PushCube-v1",
        "--env.episode_length=5",
        "--eval.n_episodes=1",
        "--eval.batch_size=1",
        "--policy.device=cpu",
        f"--output_dir={tmp_path / 'eval'}",
    )
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert [row["task_group"] for row in info["per_task"]] == ["PickCube-v1", "PushCube-v1"]
    assert info["overall"]["n_episodes"] == 2
