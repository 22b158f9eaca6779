"""The user's path through the real CLIs: lerobot-hyper-record -> lerobot-train -> lerobot-hyper-adapt ->
lerobot-eval in the Meta-World simulator (`--env.type=mw_multitask`; LeRobot's own `--env.type=metaworld`,
whose 500-step episodes of 480x480 frames take minutes, runs in tests/lora_bases.py and tests/release), plus
resuming an interrupted training run."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import SMALL_DETACH_OVERRIDES

BIN = Path(sys.executable).parent
TASKS = "reach-v3,button-press-topdown-v3"


def run(*args: str) -> str:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    result = subprocess.run([str(a) for a in args], capture_output=True, text=True, env=env)
    assert result.returncode == 0, f"{args[0]} failed:\n{result.stdout[-3000:]}\n{result.stderr[-5000:]}"
    return result.stdout + result.stderr


def policy_flags() -> list[str]:
    return [f"--policy.{k}={v}" for k, v in SMALL_DETACH_OVERRIDES.items()] + ["--policy.push_to_hub=false"]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("e2e")
    run(
        BIN / "lerobot-hyper-record",
        f"--env.task={TASKS}",
        "--episodes_per_task=1",
        "--image_size=32",
        f"--dataset.root={out / 'data'}",
        "--dataset.repo_id=local/e2e",
        "--seed=0",
    )
    run(
        BIN / "lerobot-train",
        "--policy.type=detach",
        *policy_flags(),
        "--dataset.repo_id=local/e2e",
        f"--dataset.root={out / 'data'}",
        "--batch_size=8",
        "--steps=4",
        "--save_freq=2",
        "--log_freq=2",
        "--num_workers=0",
        "--wandb.enable=false",
        f"--output_dir={out / 'train'}",
    )
    return out


@pytest.mark.slow
def test_record_train_adapt_eval(trained):
    from lerobot.envs.metaworld import TASK_DESCRIPTIONS

    checkpoint = trained / "train" / "checkpoints" / "last" / "pretrained_model"
    assert (checkpoint / "model.safetensors").is_file() and (
        checkpoint / "policy_preprocessor.json"
    ).is_file()
    instruction = TASK_DESCRIPTIONS["reach-v3"]
    printed = run(
        BIN / "lerobot-hyper-adapt",
        f"--policy.path={checkpoint}",
        "--dataset.repo_id=local/e2e",
        f"--dataset.root={trained / 'data'}",
        "--dataset.episodes=[0]",
        "--steps=3",
        "--batch_size=8",
        f"--output_dir={trained / 'adapted'}",
    )
    assert f"Adapted '{instruction}'" in printed
    adapted = trained / "adapted" / "pretrained_model"
    assert json.loads((adapted / "config.json").read_text())["adapted_instructions"] == [instruction]

    run(
        BIN / "lerobot-eval",
        f"--policy.path={adapted}",
        "--env.type=mw_multitask",
        "--env.task=reach-v3",
        "--env.observation_size=32",
        "--env.episode_length=20",
        "--eval.n_episodes=1",
        "--eval.batch_size=1",
        "--policy.device=cpu",
        f"--output_dir={trained / 'eval'}",
    )
    info = json.loads((trained / "eval" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    assert [row["task_group"] for row in info["per_task"]] == ["reach-v3"]
    # reach-v3's reward is positive at any distance to its goal: the 20 steps ran in the simulator.
    assert info["per_task"][0]["metrics"]["sum_rewards"][0] > 0


@pytest.mark.slow
def test_interrupted_training_resumes_from_its_last_checkpoint(trained):
    train_dir = trained / "train"
    step_2 = train_dir / "checkpoints" / "000002" / "pretrained_model" / "model.safetensors"
    before = step_2.read_bytes()
    last_config = train_dir / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    run(BIN / "lerobot-train", f"--config_path={last_config}", "--resume=true", "--steps=6")
    state = json.loads(
        (train_dir / "checkpoints" / "last" / "training_state" / "training_step.json").read_text()
    )
    assert state["step"] == 6
    assert step_2.read_bytes() == before, "earlier checkpoints stay intact"


def test_adapt_rejects_a_checkpoint_of_another_policy_type(tmp_path):
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig

    ACTConfig(
        pretrained_backbone_weights=None,
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (4,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))},
        device="cpu",
    ).save_pretrained(tmp_path / "act")
    result = subprocess.run(
        [
            str(BIN / "lerobot-hyper-adapt"),
            f"--policy.path={tmp_path / 'act'}",
            "--dataset.repo_id=local/x",
            f"--output_dir={tmp_path / 'out'}",
        ],
        capture_output=True,
        text=True,
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    assert result.returncode != 0
    assert "'act' checkpoint" in result.stderr and "needs a detach checkpoint" in result.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_state_only_record_train_eval(tmp_path):
    """Meta-World with no camera anywhere: state-only demos, detach trained on them, lerobot-eval in
    mw_multitask."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    run(
        BIN / "lerobot-hyper-record",
        f"--env.task={TASKS}",
        "--episodes_per_task=2",
        "--obs_type=agent_pos",
        "--full_state=true",
        f"--dataset.root={tmp_path / 'data'}",
        "--dataset.repo_id=local/state",
        "--seed=0",
    )
    features = LeRobotDatasetMetadata("local/state", root=tmp_path / "data").features
    assert {"observation.state", "observation.environment_state"} <= set(features)
    assert not any(key.startswith("observation.image") for key in features)
    flags = {**SMALL_DETACH_OVERRIDES, "chunk_size": 1, "n_action_steps": 1}
    run(
        BIN / "lerobot-train",
        "--policy.type=detach",
        *[f"--policy.{k}={v}" for k, v in flags.items()],
        "--policy.push_to_hub=false",
        "--dataset.repo_id=local/state",
        f"--dataset.root={tmp_path / 'data'}",
        "--batch_size=16",
        "--steps=4",
        "--save_freq=4",
        "--num_workers=0",
        "--wandb.enable=false",
        f"--output_dir={tmp_path / 'train'}",
    )
    checkpoint = tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"
    inputs = json.loads((checkpoint / "config.json").read_text())["input_features"]
    assert set(inputs) == {"observation.state", "observation.environment_state"}
    run(
        BIN / "lerobot-eval",
        f"--policy.path={checkpoint}",
        "--env.type=mw_multitask",
        f"--env.task={TASKS}",
        "--env.obs_type=agent_pos",
        "--env.full_state=true",
        "--env.episode_length=20",
        "--eval.n_episodes=2",
        "--eval.batch_size=2",
        "--policy.device=cpu",
        f"--output_dir={tmp_path / 'eval'}",
    )
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    assert [row["task_group"] for row in info["per_task"]] == TASKS.split(",")
    assert [len(row["metrics"]["successes"]) for row in info["per_task"]] == [2, 2]
