"""Tiny pretrained base checkpoints (ACT, DeTaCH) and CLI helpers for the hyper_lora / mt_lora tests.

A base checkpoint is written exactly as `lerobot-train` writes `pretrained_model/`: config.json,
model.safetensors and the policy pre/post-processor pipelines with the dataset's normalisation stats.
"""

import os
import subprocess
import sys
from pathlib import Path

import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs.configs import MetaworldEnv
from lerobot.envs.factory import make_env, make_env_pre_post_processors
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.scripts.lerobot_eval import eval_policy_all

from lerobot_hyper.frozen_base import FrozenBaseConfig, base_processors
from lerobot_policy_hyper.detach.configuration_detach import DetachConfig

VENV_BIN = Path(sys.executable).parent
METAWORLD_TASK = "reach-v3"
# Alternating instructions: the tiny dataset holds task 0 in frames 0-39 and task 1 in frames 40-79.
MIXED_FRAMES = [0, 45, 10, 50, 20, 60, 30, 70]


def tiny_act_config() -> ACTConfig:
    return ACTConfig(
        device="cpu",
        pretrained_backbone_weights=None,
        dim_model=32,
        dim_feedforward=64,
        n_heads=2,
        n_encoder_layers=2,
        n_decoder_layers=1,
        n_vae_encoder_layers=1,
        latent_dim=8,
        chunk_size=4,
        n_action_steps=4,
        push_to_hub=False,
    )


def tiny_detach_config() -> DetachConfig:
    return DetachConfig(
        device="cpu",
        text_encoder="minilm",
        image_size=32,
        chunk_size=4,
        n_action_steps=4,
        target_hidden_dim=32,
        target_num_hidden_layers=2,
        token_dim=32,
        win_num_layers=1,
        num_refinement_steps=1,
        push_to_hub=False,
    )


def save_base_checkpoint(config: PreTrainedConfig, dataset_root: Path, directory: Path) -> Path:
    """A freshly initialised base policy for the tiny dataset, saved as a LeRobot checkpoint directory."""
    dataset = LeRobotDataset("local/tiny", root=dataset_root)
    torch.manual_seed(0)  # the same base in every session
    policy = make_policy(config, ds_meta=dataset.meta)
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=dataset.meta.stats)
    policy.save_pretrained(directory)
    preprocessor.save_pretrained(directory)
    postprocessor.save_pretrained(directory)
    return directory


def mixed_batch(config: FrozenBaseConfig, dataset_root: Path) -> dict:
    """Frames of both instructions through the base's own preprocessor, as lerobot-train feeds them to the
    policy."""
    deltas = {"action": [i / 10 for i in config.action_delta_indices]}
    dataset = LeRobotDataset("local/tiny", root=dataset_root, delta_timestamps=deltas)
    preprocessor, _ = base_processors(config)
    return preprocessor(torch.utils.data.default_collate([dataset[i] for i in MIXED_FRAMES]))


def run_cli(name: str, *args: str, timeout: int = 900) -> subprocess.CompletedProcess:
    """Run a console script of this venv the way a user does; fail with its output when it fails."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    result = subprocess.run(
        [str(VENV_BIN / name), *args], capture_output=True, text=True, timeout=timeout, env=env
    )
    output = f"{result.stdout[-3000:]}\n{result.stderr[-6000:]}"
    assert result.returncode == 0, f"{name} failed ({result.returncode}):\n{output}"
    return result


def train_cli(policy_args: list[str], dataset_root: Path, output_dir: Path, steps: int = 4) -> Path:
    """`lerobot-train` on the tiny dataset; returns the last checkpoint's pretrained_model directory."""
    run_cli(
        "lerobot-train",
        "--dataset.repo_id=local/tiny",
        f"--dataset.root={dataset_root}",
        *policy_args,
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--batch_size=4",
        f"--steps={steps}",
        f"--save_freq={steps}",
        "--num_workers=0",
        "--wandb.enable=false",
        f"--output_dir={output_dir}",
    )
    return output_dir / "checkpoints" / "last" / "pretrained_model"


def short_eval(policy_dir: Path, max_steps: int = 4) -> dict:
    """`lerobot-eval --policy.path=<policy_dir> --env.type=metaworld --env.task=reach-v3 --eval.n_episodes=1`,
    run in-process with LeRobot's own eval functions on the real simulator, but cut to `max_steps` steps."""
    env_config = MetaworldEnv(task=METAWORLD_TASK)
    policy_config = PreTrainedConfig.from_pretrained(policy_dir, cli_overrides=["--device=cpu"])
    policy_config.pretrained_path = policy_dir
    envs = make_env(env_config, n_envs=1)
    for tasks in envs.values():
        for vector_env in tasks.values():
            vector_env.set_attr("_max_episode_steps", max_steps)
    policy = make_policy(policy_config, env_cfg=env_config)
    policy.eval()
    preprocessor, postprocessor = make_pre_post_processors(
        policy_config,
        pretrained_path=policy_dir,
        preprocessor_overrides={
            "device_processor": {"device": "cpu"},
            "rename_observations_processor": {"rename_map": {}},
        },
    )
    env_preprocessor, env_postprocessor = make_env_pre_post_processors(
        env_cfg=env_config, policy_cfg=policy_config
    )
    with torch.no_grad():
        info = eval_policy_all(
            envs, policy, env_preprocessor, env_postprocessor, preprocessor, postprocessor, n_episodes=1
        )
    for tasks in envs.values():
        for vector_env in tasks.values():
            vector_env.close()
    return info
