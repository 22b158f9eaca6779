"""Two-process DDP training of every policy type through `accelerate launch` on CPU (gloo), with the ranks
compared.

`accelerate launch --cpu --num_processes=2` starts ONE process: accelerate's CPU launcher runs the script once
and leaves the ranks to MPI (`--mpirun_hostfile`). Its torchrun launcher, selected by `--multi_gpu`, starts
the ranks; lerobot-train then builds `Accelerator(cpu=True)` (from --policy.device=cpu), which joins them over
gloo.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO_ROOT, SMALL_DETACH_OVERRIDES, make_tiny_dataset
from lora_bases import save_base_checkpoint, tiny_act_config, tiny_detach_config

BIN = Path(sys.executable).parent
CHECK_SCRIPT = REPO_ROOT / "bench" / "check_ddp_ranks.py"
ACCELERATE_TWO_CPU_RANKS = [
    BIN / "accelerate",
    "launch",
    "--multi_gpu",
    "--num_processes=2",
    "--num_cpu_threads_per_process=1",
    "--main_process_port=0",  # a free port: other runs may hold accelerate's default 29500
]
REPO_ID = "local/tiny"
# gen_hyprl at test size (as tests/policies/gen_hyprl/test_gen_hyprl.py); lists in draccus' JSON syntax.
GEN_HYPRL_SMALL = [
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
    "--policy.auxiliary_hidden_dims=[16]",
    # The zoo is behaviour cloning on the tiny dataset, with no simulator to record its policies' rollouts.
    "--policy.pairing=task",
]


def run(*args) -> str:
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result = subprocess.run([str(a) for a in args], capture_output=True, text=True, env=env)
    assert result.returncode == 0, f"{args[:3]} failed:\n{result.stdout[-4000:]}\n{result.stderr[-6000:]}"
    return result.stdout + result.stderr


def train_flags(root: Path, output_dir: Path, policy_flags: list[str], batch_size: int = 4) -> list[str]:
    return [
        *policy_flags,
        "--policy.push_to_hub=false",
        f"--dataset.repo_id={REPO_ID}",
        f"--dataset.root={root}",
        f"--batch_size={batch_size}",
        "--steps=3",
        "--save_freq=3",
        "--log_freq=1",
        "--num_workers=0",
        "--wandb.enable=false",
        f"--output_dir={output_dir}",
    ]


def last_checkpoint(output_dir: Path) -> Path:
    return output_dir / "checkpoints" / "last" / "pretrained_model"


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("ddp") / "tiny"
    make_tiny_dataset(root, image_size=32)
    return root


def run_cli(main, *argv: str) -> None:
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sys, "argv", ["cli", *argv])
        main()


@pytest.fixture(scope="module")
def gen_hyprl_hyplatent_start(dataset_root, tmp_path_factory):
    """A zoo of the tiny dataset and gen_hyprl's first two stages, trained single-process (nothing in them is
    specific to DDP): the start of the hyplatent stage, the first one whose training samples and acts."""
    from lerobot.scripts.lerobot_train import main as train_main

    from lerobot_hyper_envs.zoo.build import main as zoo_main

    work = tmp_path_factory.mktemp("gen_hyprl_ddp")
    zoo = work / "zoo"
    run_cli(
        zoo_main,
        "--source=bc",
        f"--dataset.repo_id={REPO_ID}",
        f"--dataset.root={dataset_root}",
        f"--output_dir={zoo}",
        "--steps=20",
        "--save_from_step=10",
        "--save_every=10",
        "--seeds_per_task=1",
        "--hidden_dim=16",
        "--image_size=4",
    )
    previous = None
    for stage in ("autoencoder", "embedding"):
        start = (
            ["--policy.type=gen_hyprl", f"--policy.zoo_path={zoo}", "--policy.device=cpu", *GEN_HYPRL_SMALL]
            if previous is None
            else [f"--policy.path={previous}"]
        )
        flags = train_flags(dataset_root, work / stage, [*start, f"--policy.stage={stage}"], batch_size=8)
        run_cli(train_main, *flags)
        previous = last_checkpoint(work / stage)
    return previous


@pytest.fixture(scope="module")
def bases(dataset_root, tmp_path_factory):
    directory = tmp_path_factory.mktemp("bases")
    return {
        "act": save_base_checkpoint(tiny_act_config(), dataset_root, directory / "act"),
        "detach": save_base_checkpoint(tiny_detach_config(), dataset_root, directory / "detach"),
    }


def case_flags(case: str, request) -> tuple[list[str], list[str]]:
    """The policy's lerobot-train flags and the check script's own flags; fixtures are built only when
    needed."""
    if case == "detach":
        return ["--policy.type=detach", *[f"--policy.{k}={v}" for k, v in SMALL_DETACH_OVERRIDES.items()]], []
    if case == "hyper_lora":
        act_base = request.getfixturevalue("bases")["act"]
        return [
            "--policy.type=hyper_lora",
            f"--policy.base_policy_path={act_base}",
            "--policy.text_encoder=minilm",
            "--policy.device=cpu",
        ], []
    if case == "mt_lora":
        detach_base = request.getfixturevalue("bases")["detach"]
        return [
            "--policy.type=mt_lora",
            f"--policy.base_policy_path={detach_base}",
            "--policy.device=cpu",
        ], []
    # gen_hyprl: the discriminator trains on every second step by design, so lerobot-train's own
    # find_unused_parameters=True (the check still requires every parameter to get a gradient on some step).
    start = request.getfixturevalue("gen_hyprl_hyplatent_start")
    return (
        [f"--policy.path={start}", "--policy.stage=hyplatent", "--policy.use_hypformer=false"],
        ["--find_unused_parameters=true"],
    )


@pytest.mark.slow
def test_lerobot_train_runs_two_ranks(dataset_root, tmp_path):
    flags = ["--policy.type=detach", *[f"--policy.{k}={v}" for k, v in SMALL_DETACH_OVERRIDES.items()]]
    log = run(
        *ACCELERATE_TWO_CPU_RANKS,
        BIN / "lerobot-train",
        *train_flags(dataset_root, tmp_path / "train", flags),
    )
    assert "Effective batch size: 4 x 2 = 8" in log
    assert "End of training" in log
    assert (last_checkpoint(tmp_path / "train") / "model.safetensors").exists()


def check_ranks(dataset_root: Path, output_dir: Path, flags: list[str], check_flags: list[str]) -> dict:
    run(*ACCELERATE_TWO_CPU_RANKS, CHECK_SCRIPT, *train_flags(dataset_root, output_dir, flags), *check_flags)
    report = json.loads((output_dir / "ddp_ranks.json").read_text())
    assert report["num_processes"] == 2 and report["backend"] == "gloo"
    assert all(report["identical_across_ranks"].values()), report["identical_across_ranks"]
    for rank in report["ranks"]:
        assert rank["trainable_parameters_without_gradient"] == [], rank
        assert all(value for key, value in rank.items() if key.startswith("cache_")), rank
    assert report["ok"]
    return report


# What each case must have compared across ranks; the cache checks exist only where the policy caches
# per-instruction values (mt_lora's one shared LoRA has none; gen_hyprl's hyplatent stage can act only after
# it).
EXPECTED_CHECKS = {
    "detach": [
        "parameters",
        "trainable_parameters_without_gradient",
        "actions",
        "cache_matches_fresh_weights",
        "cache_refreshed_after_training",
    ],
    "hyper_lora": [
        "parameters",
        "trainable_parameters_without_gradient",
        "actions",
        "cache_matches_fresh_weights",
        "cache_refreshed_after_training",
    ],
    "mt_lora": ["parameters", "trainable_parameters_without_gradient", "actions"],
    "gen_hyprl_hyplatent": [
        "parameters",
        "trainable_parameters_without_gradient",
        "actions",
        "cache_matches_fresh_weights",
    ],
    "gen_hyprl_hypformer": [
        "parameters",
        "trainable_parameters_without_gradient",
        "actions",
        "cache_matches_fresh_weights",
        "cache_refreshed_after_training",
    ],
}


@pytest.mark.slow
@pytest.mark.parametrize("case", ["detach", "hyper_lora", "mt_lora", "gen_hyprl_hyplatent"])
def test_ranks_stay_identical_with_no_unused_parameters(case, request, dataset_root, tmp_path):
    # LeRobot's training loop with find_unused_parameters=False: DDP raises if a parameter gets no gradient.
    flags, check_flags = case_flags(case, request)
    report = check_ranks(dataset_root, tmp_path / "train", flags, check_flags)
    assert sorted(report["identical_across_ranks"]) == sorted(EXPECTED_CHECKS[case])
    if case == "gen_hyprl_hyplatent":  # continue with the last stage, from this one's checkpoint under DDP
        hypformer = check_ranks(
            dataset_root,
            tmp_path / "hypformer",
            [
                f"--policy.path={last_checkpoint(tmp_path / 'train')}",
                "--policy.stage=hypformer",
                "--policy.use_hypformer=true",
            ],
            [],
        )
        assert sorted(hypformer["identical_across_ranks"]) == sorted(EXPECTED_CHECKS["gen_hyprl_hypformer"])
