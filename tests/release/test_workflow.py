"""The user's workflow through LeRobot's own CLIs, in whichever LeRobot this venv has (the 0.7 suite runs it
in the wheel-installed .venv07): record Meta-World demos, `lerobot-train` each policy type on them,
`lerobot-eval` it in `--env.type=mw_multitask` (every task in one run), reload it bit for bit, fine-tune
detach with LeRobot's `--peft`, and write each checkpoint's model card. Sizes are tiny: behaviour, not skill,
is under test."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from lerobot_hyper.lerobot_compat import tracking_disabled_flags

BIN = Path(sys.executable).parent
TASKS = ("reach-v3", "button-press-topdown-v3")
EPISODE_STEPS = 4  # Meta-World steps per evaluation episode (--env.episode_length)
DETACH = [
    "--policy.type=detach",
    "--policy.text_encoder=minilm",
    "--policy.image_size=32",
    "--policy.chunk_size=4",
    "--policy.n_action_steps=4",
    "--policy.target_hidden_dim=32",
    "--policy.target_num_hidden_layers=2",
    "--policy.token_dim=32",
    "--policy.win_num_layers=1",
    "--policy.num_refinement_steps=1",
]
ACT = [
    "--policy.type=act",
    "--policy.pretrained_backbone_weights=null",
    "--policy.dim_model=32",
    "--policy.dim_feedforward=64",
    "--policy.n_heads=2",
    "--policy.n_encoder_layers=2",
    "--policy.n_decoder_layers=1",
    "--policy.n_vae_encoder_layers=1",
    "--policy.latent_dim=8",
    "--policy.chunk_size=4",
    "--policy.n_action_steps=4",
]
GEN_HYPRL = [
    "--policy.autoencoder_latent_dim=32",
    "--policy.embedding_dim=8",
    "--policy.embedding_hidden_dim=32",
    "--policy.embedding_final_hidden_dim=16",
    "--policy.embedding_trajectory_steps=5",
    "--policy.noise_dim=8",
    "--policy.generator_hidden_dims=[32,16]",
    "--policy.discriminator_hidden_dims=[32,16]",
    "--policy.num_latent_samples=4",
    "--policy.hypformer_dim=16",
    "--policy.hypformer_num_heads=4",
    "--policy.hypformer_feedforward_dim=32",
]


def run(name: str, *args, cwd: Path | None = None) -> str:
    """A console script of this venv, as a user runs it; fails the test with its output if it fails."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    result = subprocess.run(
        [str(BIN / name), *map(str, args)], capture_output=True, text=True, env=env, cwd=cwd, timeout=1200
    )
    assert result.returncode == 0, (
        f"{name} failed ({result.returncode}):\n{result.stdout[-3000:]}\n{result.stderr[-6000:]}"
    )
    return result.stdout + result.stderr


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("release") / "mw"
    printed = run(
        "lerobot-hyper-record",
        f"--env.task={','.join(TASKS)}",
        "--episodes_per_task=1",
        "--image_size=32",
        f"--dataset.root={root}",
        "--dataset.repo_id=local/mw",
        "--seed=0",
    )
    assert all(f"{task} " in printed for task in TASKS)
    return root


def train(output_dir: Path, data: Path, *policy_args, steps: int = 4, repo_id: str = "local/mw") -> Path:
    """`lerobot-train` on the dataset `repo_id` at `data` (default: the recorded demos); returns the last
    checkpoint's pretrained_model directory."""
    printed = run(
        "lerobot-train",
        *policy_args,
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        f"--dataset.repo_id={repo_id}",
        f"--dataset.root={data}",
        "--batch_size=8",
        f"--steps={steps}",
        f"--save_freq={steps}",
        "--log_freq=1",
        "--num_workers=0",
        *tracking_disabled_flags(),
        f"--output_dir={output_dir}",
    )
    assert f"step:{steps} " in printed
    return output_dir / "checkpoints" / "last" / "pretrained_model"


def evaluate(
    checkpoint: Path,
    output_dir: Path,
    episodes: int = 1,
    use_async_envs: bool = False,
    observation: tuple[str, ...] = ("--env.observation_size=32",),
) -> dict:
    """`lerobot-eval` of both recorded tasks in one `--env.type=mw_multitask` run, `episodes` episodes each
    (one sub-env per episode, in worker processes with `use_async_envs`); `observation`: the env's observation
    arguments."""
    run(
        "lerobot-eval",
        f"--policy.path={checkpoint}",
        "--env.type=mw_multitask",
        f"--env.task={','.join(TASKS)}",
        *observation,
        f"--env.episode_length={EPISODE_STEPS}",
        f"--eval.n_episodes={episodes}",
        f"--eval.batch_size={episodes}",
        f"--eval.use_async_envs={str(use_async_envs).lower()}",
        "--policy.device=cpu",
        f"--output_dir={output_dir}",
    )
    info = json.loads((output_dir / "eval_info.json").read_text())
    assert [(row["task_group"], row["task_id"]) for row in info["per_task"]] == [(task, 0) for task in TASKS]
    assert list(info["per_group"]) == list(TASKS) and info["overall"]["n_episodes"] == episodes * len(TASKS)
    for row in info["per_task"]:
        rewards = row["metrics"]["sum_rewards"]
        assert len(rewards) == episodes and all(0 <= reward < 10 * EPISODE_STEPS for reward in rewards)
        if row["task_group"] == "reach-v3":  # its reward is positive at any distance to the goal
            assert all(reward > 0 for reward in rewards)
    return info


def assert_reloads_identically(checkpoint: Path, data: Path, tmp_path: Path) -> None:
    """from_pretrained -> same weights (atol 0) and same actions; saving it again gives the same weights."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    import lerobot_policy_hyper  # noqa: F401

    config = PreTrainedConfig.from_pretrained(checkpoint)
    policy_cls = get_policy_class(config.type)
    saved = load_file(checkpoint / "model.safetensors")
    first = policy_cls.from_pretrained(checkpoint)
    state = first.state_dict()
    for key, tensor in saved.items():
        assert torch.equal(state[key], tensor), key
    first.save_pretrained(tmp_path / "again")
    assert load_file(tmp_path / "again" / "model.safetensors").keys() == saved.keys()
    second = policy_cls.from_pretrained(tmp_path / "again")
    if config.type == "gen_hyprl":
        return  # its actions are sampled policies; their weights are compared above
    preprocessor, _ = make_pre_post_processors(config, pretrained_path=str(checkpoint))
    deltas = (
        {"action": [i / 80 for i in config.action_delta_indices]} if config.action_delta_indices else None
    )
    dataset = LeRobotDataset("local/mw", root=data, delta_timestamps=deltas)
    batch = preprocessor(torch.utils.data.default_collate([dataset[0], dataset[60]]))
    with torch.no_grad():
        assert torch.equal(first.predict_action_chunk(batch), second.predict_action_chunk(batch))


@pytest.fixture(scope="module")
def detach_checkpoint(data, tmp_path_factory) -> Path:
    return train(tmp_path_factory.mktemp("detach") / "train", data, *DETACH)


@pytest.fixture(scope="module")
def act_checkpoint(data, tmp_path_factory) -> Path:
    return train(tmp_path_factory.mktemp("act") / "train", data, *ACT)


def test_detach_trains_evaluates_every_task_in_worker_processes_and_reloads(
    detach_checkpoint, data, tmp_path
):
    assert json.loads((detach_checkpoint / "config.json").read_text())["type"] == "detach"
    info = evaluate(detach_checkpoint, tmp_path / "eval", episodes=2, use_async_envs=True)
    # Two sub-envs of a task start from different seeds, so their episodes differ.
    assert all(len(set(row["metrics"]["sum_rewards"])) == 2 for row in info["per_task"])
    assert_reloads_identically(detach_checkpoint, data, tmp_path)


@pytest.mark.parametrize("base", ["act", "detach"])
def test_hyper_lora_trains_on_a_base_and_evaluates(base, act_checkpoint, detach_checkpoint, data, tmp_path):
    base_checkpoint = {"act": act_checkpoint, "detach": detach_checkpoint}[base]
    checkpoint = train(
        tmp_path / "train",
        data,
        "--policy.type=hyper_lora",
        f"--policy.base_policy_path={base_checkpoint}",
        "--policy.text_encoder=minilm",
        "--policy.context_dim=32",
        "--policy.mlp_hidden_dim=32",
    )
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["base_embedded"] is True and config["base_config"]["type"] == base
    evaluate(checkpoint, tmp_path / "eval")
    assert_reloads_identically(checkpoint, data, tmp_path)


def test_mt_lora_trains_on_an_act_base_and_evaluates(act_checkpoint, data, tmp_path):
    checkpoint = train(
        tmp_path / "train",
        data,
        "--policy.type=mt_lora",
        f"--policy.base_policy_path={act_checkpoint}",
        "--policy.lora_rank=4",
        "--policy.lora_alpha=4",
    )
    evaluate(checkpoint, tmp_path / "eval")
    assert_reloads_identically(checkpoint, data, tmp_path)


def test_gen_hyprl_zoo_stages_and_eval(data, tmp_path):
    """A behaviour-cloning zoo measured and rolled out in mw_multitask, the four training stages on the zoo's
    rollouts (each policy paired with its own episodes), then lerobot-eval."""
    zoo = tmp_path / "zoo"
    run(
        "lerobot-hyper-zoo",
        "--source=bc",
        "--dataset.repo_id=local/mw",
        f"--dataset.root={data}",
        f"--output_dir={zoo}",
        "--steps=10",
        "--save_from_step=5",
        "--save_every=5",
        "--seeds_per_task=2",
        "--hidden_dim=16",
        "--image_size=4",
        "--env.type=mw_multitask",
        "--env.observation_size=32",
        f"--env.episode_length={EPISODE_STEPS}",
    )
    manifest = json.loads((zoo / "manifest.json").read_text())
    entries = manifest["entries"]
    assert {entry["task"] for entry in entries} == set(TASKS)
    assert all(entry["success"] in (0.0, 1.0) and entry["mean_return"] >= 0 for entry in entries)
    assert all(entry["mean_return"] > 0 for entry in entries if entry["task"] == "reach-v3")
    previous = None
    for stage in ("autoencoder", "embedding", "hyplatent", "hypformer"):
        start = (
            ["--policy.type=gen_hyprl", f"--policy.zoo_path={zoo}", *GEN_HYPRL]
            if previous is None
            else [f"--policy.path={previous}"]
        )
        previous = train(
            tmp_path / stage,
            zoo / "rollouts",
            *start,
            f"--policy.stage={stage}",
            steps=2,
            repo_id=manifest["rollouts_repo_id"],
        )
        assert json.loads((previous / "config.json").read_text())["stage"] == stage
    evaluate(previous, tmp_path / "eval")
    assert_reloads_identically(previous, data, tmp_path)


def test_lerobots_peft_flow_fine_tunes_detach(detach_checkpoint, data, tmp_path):
    """`lerobot-train --policy.path=<detach checkpoint> --peft.method_type=LORA`: LoRA on detach's default
    targets (the hypernetwork's feed-forward layers) only, then `lerobot-eval` of the adapter checkpoint."""
    checkpoint = train(
        tmp_path / "train",
        data,
        f"--policy.path={detach_checkpoint}",
        "--peft.method_type=LORA",
        "--peft.r=4",
    )
    adapter = load_file(checkpoint / "adapter_model.safetensors")
    assert adapter and all("lora_" in key and ".hypernetwork." in key for key in adapter)
    assert json.loads((checkpoint / "config.json").read_text())["use_peft"] is True
    evaluate(checkpoint, tmp_path / "eval")


def test_model_card_of_a_trained_checkpoint(detach_checkpoint, data):
    printed = run("lerobot-hyper-model-card", f"--policy.path={detach_checkpoint}")
    assert "Model card written to" in printed
    card = (detach_checkpoint / "README.md").read_text()
    import lerobot

    for expected in (
        "# DeTaCH policy (`detach`)",
        "*DeTaCH: Decoupling Tasks and Control via a Meta-Gradient Hypernetwork*",
        "| `observation.image` (input) | VISUAL | `(3, 32, 32)` |",
        "| `action` (output) | ACTION | `(4,)` |",
        "| Training steps | 4 |",
        "| Batch size | 8 |",
        f"| LeRobot version | {lerobot.__version__} |",
        "- **Episodes:** 2",
        "- **Frame rate:** 80 FPS",
        'pip install "lerobot_policy_hyper[metaworld,text]"',
        "--env.type=metaworld",
    ):
        assert expected in card, expected
    from lerobot_hyper_envs.metaworld.splits import TASK_DESCRIPTIONS

    assert all(f'"{TASK_DESCRIPTIONS[task]}"' in card for task in TASKS)


def test_state_only_detach_evaluates_with_videos(tmp_path):
    """Meta-World with no camera: state-only demos, detach trained on them, `lerobot-eval` in mw_multitask.
    LeRobot 0.7 draws its videos from the observations' camera, which a state-only env does not observe: the
    env shows a blank video frame, and the policy never sees it."""
    data = tmp_path / "state"
    run(
        "lerobot-hyper-record",
        f"--env.task={','.join(TASKS)}",
        "--episodes_per_task=1",
        "--obs_type=agent_pos",
        "--full_state=true",
        f"--dataset.root={data}",
        "--dataset.repo_id=local/state",
        "--seed=0",
    )
    detach = [arg for arg in DETACH if "chunk_size" not in arg and "n_action_steps" not in arg]
    checkpoint = train(
        tmp_path / "train",
        data,
        *detach,
        "--policy.chunk_size=1",
        "--policy.n_action_steps=1",
        steps=2,
        repo_id="local/state",
    )
    inputs = json.loads((checkpoint / "config.json").read_text())["input_features"]
    assert set(inputs) == {"observation.state", "observation.environment_state"}
    info = evaluate(
        checkpoint,
        tmp_path / "eval",
        episodes=2,
        observation=("--env.obs_type=agent_pos", "--env.full_state=true"),
    )
    videos = info["overall"]["video_paths"]
    assert len(videos) == 2 * len(TASKS) and all(Path(video).stat().st_size > 0 for video in videos)
