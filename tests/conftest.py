"""Test-wide settings: nothing may reach the Hub, MuJoCo renders offscreen, threads match the 2-core
machine."""

import os

os.environ["HF_HUB_OFFLINE"] = "1"
os.environ["HF_DATASETS_OFFLINE"] = "1"
os.environ["TRANSFORMERS_OFFLINE"] = "1"
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")

import sys
from pathlib import Path

import numpy as np
import pytest

# The checkout the tests run from: recipes/, bench/, docs/ and the package sources are read from it.
REPO_ROOT = Path(__file__).resolve().parent.parent
# Verdict of scripts/probe_maniskill_renderer.py, written by the set-up: `ok` or `unavailable: <error>`.
MANISKILL_RENDERER = Path(sys.prefix) / ".maniskill-renderer"


def pytest_collection_modifyitems(config, items):
    """Run the `maniskill` group where the set-up found a working renderer and the `libero` group where it
    installed LIBERO; elsewhere skip them, saying why (`pytest -rs` lists every skip)."""
    import importlib.util

    if MANISKILL_RENDERER.is_file():
        verdict = MANISKILL_RENDERER.read_text().strip()
    else:
        verdict = (
            "not probed: the set-up ran with WITH_MANISKILL=0; run WITH_MANISKILL=1 bash scripts/setup_env.sh"
        )
    skips = {}
    if verdict != "ok":
        skips["maniskill"] = pytest.mark.skip(reason=f"ManiSkill 3 cannot render on this machine ({verdict})")
    if importlib.util.find_spec("libero") is None:
        skips["libero"] = pytest.mark.skip(
            reason="LIBERO is not installed: the set-up ran with WITH_LIBERO=0; "
            "run WITH_LIBERO=1 bash scripts/setup_env.sh"
        )
    for item in items:
        for group, skip in skips.items():
            if group in item.keywords:
                item.add_marker(skip)
    items.sort(key=start_order)


def start_order(item) -> int:
    """Longest first, so that parallel workers (pytest-xdist, `make test`) end together instead of one worker
    running a recipe of several minutes after the others are done: tests/recipes/ (whole recipes and their
    dry runs), then the other `slow` tests, then the rest, each in collection order (a stable sort; every
    worker sorts alike)."""
    if item.path.parent.name == "recipes":
        return 0
    return 1 if "slow" in item.keywords else 2


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny networks on 2 shared cores: more torch threads only contend."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


TINY_TASKS = ("reach the red goal", "push the puck to the goal")


def make_tiny_dataset(
    root,
    num_episodes_per_task=2,
    frames=20,
    image_size=32,
    with_image=True,
    seed=0,
    state_dim=4,
    action_dim=4,
    nonfinite=None,
):
    """A small LeRobotDataset on disk whose actions depend on state and instruction, so a policy can fit it.
    `nonfinite=(key, value)` writes `value` (NaN or inf) into the first entry of `key` in the 4th frame."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "observation.state": {"dtype": "float32", "shape": (state_dim,), "names": None},
        "action": {"dtype": "float32", "shape": (action_dim,), "names": None},
    }
    if with_image:
        features["observation.image"] = {
            "dtype": "image",
            "shape": (image_size, image_size, 3),
            "names": ["height", "width", "channels"],
        }
    dataset = LeRobotDataset.create(
        repo_id="local/tiny", fps=10, root=root, features=features, use_videos=False
    )
    rng = np.random.default_rng(seed)
    written = 0
    for task_index, task in enumerate(TINY_TASKS):
        sign = 1.0 if task_index == 0 else -1.0
        for _ in range(num_episodes_per_task):
            state = rng.uniform(-1, 1, state_dim).astype(np.float32)
            for _ in range(frames):
                frame = {
                    "observation.state": state.copy(),
                    "action": np.resize(np.tanh(sign * state), action_dim).astype(np.float32),
                    "task": task,
                }
                if with_image:
                    frame["observation.image"] = rng.integers(
                        0, 255, (image_size, image_size, 3), dtype=np.uint8
                    )
                if nonfinite is not None and written == 3:
                    frame[nonfinite[0]][0] = nonfinite[1]
                dataset.add_frame(frame)
                written += 1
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
    from lerobot_hyper_envs.dataset_writer import OutputDatasetConfig
    from lerobot_hyper_envs.metaworld.record import MetaworldRecordConfig, MetaworldTasksConfig, record

    root = tmp_path_factory.mktemp("recorded") / "metaworld"
    record(
        MetaworldRecordConfig(
            env=MetaworldTasksConfig(task=",".join(RECORDED_TASKS)),
            episodes_per_task=1,
            dataset=OutputDatasetConfig(repo_id="local/metaworld_test", root=root),
            image_size=32,
            seed=0,
        )
    )
    return root


# A detach small enough for 2 CPU cores, with every stage of the hypernetwork present.
SMALL_DETACH_OVERRIDES = {
    "text_encoder": "minilm",
    "device": "cpu",
    "image_size": 32,
    "chunk_size": 4,
    "n_action_steps": 4,
    "target_hidden_dim": 32,
    "target_num_hidden_layers": 2,
    "token_dim": 32,
    "win_num_layers": 1,
    "num_refinement_steps": 1,
    "vision_backbone": "resnet18",
}


# A gen_hyprl small enough for 2 CPU cores, with all three stages and the behaviour embedding present.
SMALL_GEN_HYPRL_OVERRIDES = dict(
    autoencoder_latent_dim=32,
    embedding_dim=8,
    embedding_hidden_dim=32,
    embedding_final_hidden_dim=16,
    embedding_trajectory_steps=5,
    noise_dim=8,
    generator_hidden_dims=[32, 16],
    discriminator_hidden_dims=[32, 16],
    auxiliary_hidden_dims=[16],
    num_latent_samples=4,
    hypformer_dim=16,
    hypformer_num_heads=4,
    hypformer_feedforward_dim=32,
)


def run_cli(*args) -> str:
    """Run a CLI (a path in the venv's bin and its flags); fail the test with its output if it fails."""
    import subprocess

    result = subprocess.run([str(a) for a in args], capture_output=True, text=True)
    assert result.returncode == 0, f"{args[0]} failed:\n{result.stdout[-3000:]}\n{result.stderr[-5000:]}"
    return result.stdout + result.stderr


LIBERO_DEMOS, LIBERO_DEMO_STEPS = 2, 10


@pytest.fixture(scope="session")
def libero_replayed(tmp_path_factory):
    """(dataset root, instruction, printed summary): LIBERO-90 task 0 demo file written by the LIBERO
    simulator (tests/libero_demos.py), then replayed by `lerobot-hyper-libero-replay` into the lerobot/libero
    schema.
    """
    from libero_demos import write_libero_demo_file

    out = tmp_path_factory.mktemp("libero")
    instruction = write_libero_demo_file(
        out / "demo.hdf5", task_id=0, num_demos=LIBERO_DEMOS, steps=LIBERO_DEMO_STEPS
    )
    printed = run_cli(
        Path(sys.executable).parent / "lerobot-hyper-libero-replay",
        f"--hdf5={out / 'demo.hdf5'}",
        f"--dataset.root={out / 'data'}",
        "--dataset.repo_id=local/libero_test",
        "--keep_failed=true",
    )
    return out / "data", instruction, printed


SAC_ZOO_TASKS = (
    "reach-v3",
    "button-press-topdown-v3",
)  # RECORDED_TASKS: the demos fixture has the same tasks
SAC_ZOO_STEPS = (40, 60)
SAC_ZOO_EPISODE_LENGTH = 30


def run_zoo_builder(*argv: str) -> None:
    """`lerobot-hyper-zoo` in this process (its flags in `argv`)."""
    from lerobot_hyper_envs.zoo.build import main

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sys, "argv", ["lerobot-hyper-zoo", *argv])
        main()


@pytest.fixture(scope="session")
def metaworld_sac_zoo(tmp_path_factory):
    """A stable-baselines3 SAC zoo on Meta-World's 39-d state (2 tasks x 2 checkpoints, 30-step episodes),
    each policy measured once and its own rollout recorded: the paper's zoo at a test size."""
    root = tmp_path_factory.mktemp("sac_zoo") / "zoo"
    run_zoo_builder(
        "--source=sac",
        "--env.type=mw_multitask",
        f"--env.task={','.join(SAC_ZOO_TASKS)}",
        "--env.obs_type=agent_pos",
        "--env.full_state=true",
        f"--env.episode_length={SAC_ZOO_EPISODE_LENGTH}",
        f"--output_dir={root}",
        f"--steps={SAC_ZOO_STEPS[-1]}",
        f"--save_from_step={SAC_ZOO_STEPS[0]}",
        f"--save_every={SAC_ZOO_STEPS[1] - SAC_ZOO_STEPS[0]}",
        "--sac_learning_starts=20",
        "--sac_batch_size=32",
        "--hidden_dim=16",
        "--eval_episodes=1",
        "--rollout_episodes=1",
    )
    return root
