"""Test-wide settings: nothing may reach the Hub, MuJoCo renders offscreen, threads match the 2-core machine."""

import os

os.environ["HF_HUB_OFFLINE"] = "1"
os.environ["HF_DATASETS_OFFLINE"] = "1"
os.environ["TRANSFORMERS_OFFLINE"] = "1"
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")

import numpy as np
import pytest

TINY_TASKS = ("reach the red goal", "push the puck to the goal")


def make_tiny_dataset(root, num_episodes_per_task=2, frames=20, image_size=32, with_image=True, seed=0):
    """A small LeRobotDataset on disk whose actions depend on state and instruction, so a policy can fit it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "observation.state": {"dtype": "float32", "shape": (4,), "names": None},
        "action": {"dtype": "float32", "shape": (4,), "names": None},
    }
    if with_image:
        features["observation.image"] = {
            "dtype": "image", "shape": (image_size, image_size, 3), "names": ["height", "width", "channels"],
        }
    dataset = LeRobotDataset.create(repo_id="local/tiny", fps=10, root=root, features=features, use_videos=False)
    rng = np.random.default_rng(seed)
    for task_index, task in enumerate(TINY_TASKS):
        sign = 1.0 if task_index == 0 else -1.0
        for _ in range(num_episodes_per_task):
            state = rng.uniform(-1, 1, 4).astype(np.float32)
            for _ in range(frames):
                frame = {
                    "observation.state": state.copy(),
                    "action": np.tanh(sign * state).astype(np.float32),
                    "task": task,
                }
                if with_image:
                    frame["observation.image"] = rng.integers(0, 255, (image_size, image_size, 3), dtype=np.uint8)
                dataset.add_frame(frame)
                state = np.clip(state + 0.05 * sign, -1, 1).astype(np.float32)
            dataset.save_episode()
    dataset.finalize()
    return dataset


@pytest.fixture(scope="session")
def tiny_dataset_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("datasets") / "tiny"
    make_tiny_dataset(root)
    return root


RECORDED_TASKS = ("reach-v3", "button-press-topdown-v3")


@pytest.fixture(scope="session")
def recorded_metaworld_root(tmp_path_factory):
    """Two Meta-World tasks x 1 scripted-expert episode, recorded in the real simulator at 32x32."""
    from lerobot_hyper_envs.metaworld.record import MetaworldRecordConfig, MetaworldTasksConfig, record

    root = tmp_path_factory.mktemp("recorded") / "metaworld"
    record(
        MetaworldRecordConfig(
            env=MetaworldTasksConfig(task=",".join(RECORDED_TASKS)), episodes_per_task=1, root=root,
            repo_id="local/metaworld_test", image_size=32, seed=0,
        )
    )
    return root


# A detach small enough for 2 CPU cores, with every stage of the hypernetwork present.
SMALL_DETACH_OVERRIDES = {
    "text_encoder": "minilm", "device": "cpu", "image_size": 32, "chunk_size": 4, "n_action_steps": 4,
    "target_hidden_dim": 32, "target_num_hidden_layers": 2, "token_dim": 32, "win_num_layers": 1,
    "num_refinement_steps": 1, "vision_backbone": "resnet18",
}
