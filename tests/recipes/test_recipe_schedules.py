"""Every training recipe's learning-rate schedule decays over that recipe's own steps.

Each recipe prints the commands it would run (DRY_RUN=1); its lerobot-train arguments are parsed by LeRobot's
own config (`TrainPipelineConfig`, the policy's optimiser and scheduler presets applied as lerobot-train
applies them), and LeRobot's scheduler is built for the run's steps: at the middle of training the rate must
be halfway down the cosine, not at its floor (a decay over fewer steps than the run) nor at its peak.

Recipes that adapt a base they train first (hyper_lora, mt_lora) are printed twice: the base the first
printout trains is then saved untrained (its config, with the features of the dataset it would train on) where
the adapters read it, so that the second printout has their commands as the recipe runs them, MT-LoRA's
parameter-matched rank included.
"""

import os
import shlex
import subprocess
from pathlib import Path

import draccus
import draccus.wrappers.docstring
import pytest
import torch
from conftest import REPO_ROOT
from lerobot.configs.train import TrainPipelineConfig
from lerobot.configs.types import FeatureType, PolicyFeature

import lerobot_policy_hyper  # noqa: F401  registers the policy types the recipes train
from lerobot_hyper_envs.metaworld.configuration import MetaworldMultitaskEnvConfig

RECIPES = {
    "detach_libero90.sh": {"TRAIN_EPISODES": "all", "TRAIN_TASK_IDS": "[0]", "HELD_OUT_TASK_IDS": "[0]"},
    "detach_metaworld_ml45.sh": {},
    "detach_mt10.sh": {"METHODS": "detach_t3 monolithic act", "SEEDS": "1000"},
    "hyper_lora_domain_adaptation.sh": {"SEEDS": "1000"},
    "hyper_lora_simpler.sh": {"SEEDS": "1000", "DEVICE": "cpu", "TEXT_ENCODER": "minilm"},
}
# The features of the datasets the bases of the adapter recipes train on (the Meta-World state recording,
# ManiSkill's Bridge layout).
BASE_FEATURES = {
    "hyper_lora_domain_adaptation.sh": {
        "observation.state": PolicyFeature(FeatureType.STATE, (4,)),
        "observation.environment_state": PolicyFeature(FeatureType.ENV, (39,)),
        "action": PolicyFeature(FeatureType.ACTION, (4,)),
    },
    "hyper_lora_simpler.sh": {
        "observation.images.image_0": PolicyFeature(FeatureType.VISUAL, (3, 256, 256)),
        "observation.state": PolicyFeature(FeatureType.STATE, (8,)),
        "action": PolicyFeature(FeatureType.ACTION, (7,)),
    },
}
BASE_PATH = "--policy.base_policy_path="
_NO_HELP = draccus.wrappers.docstring.AttributeDocString()


@pytest.fixture(autouse=True)
def no_help_texts(monkeypatch):
    """draccus reads every config field's help text from its class's source as it builds the parser (about
    10 s per parse with LeRobot 0.4.4's draccus 0.10); the schedule does not depend on help texts."""
    monkeypatch.setattr(draccus.wrappers.docstring, "get_attribute_docstring", lambda *_: _NO_HELP)


def train_commands(recipe: str, environment: dict, tmp_path: Path) -> list[list[str]]:
    env = {
        **os.environ,
        "DRY_RUN": "1",
        "OUT": str(tmp_path / "out"),
        "RESULTS": str(tmp_path / "results"),
        **environment,
    }
    printed = subprocess.run(
        ["bash", str(REPO_ROOT / "recipes" / recipe)], env=env, capture_output=True, text=True, check=True
    ).stdout
    return [shlex.split(line)[1:] for line in printed.splitlines() if "lerobot-train" in line.split(" ")[0]]


def save_untrained_bases(commands: list[list[str]], features: dict[str, PolicyFeature]) -> None:
    """Save the config of every base the adapter commands read, as its training command configures it."""
    bases = {arg.removeprefix(BASE_PATH) for args in commands for arg in args if arg.startswith(BASE_PATH)}
    for args in commands:
        output_dir = next(arg.split("=", 1)[1] for arg in args if arg.startswith("--output_dir="))
        checkpoint = Path(output_dir) / "checkpoints" / "last" / "pretrained_model"
        if str(checkpoint) in bases:
            policy = draccus.parse(TrainPipelineConfig, args=args).policy
            policy.input_features = {k: f for k, f in features.items() if f.type is not FeatureType.ACTION}
            policy.output_features = {k: f for k, f in features.items() if f.type is FeatureType.ACTION}
            checkpoint.mkdir(parents=True)
            policy._save_pretrained(checkpoint)


def check_schedule(recipe: str, args: list[str]) -> None:
    cfg = draccus.parse(TrainPipelineConfig, args=args)
    cfg.validate()
    peak, floor = cfg.scheduler.peak_lr, cfg.scheduler.decay_lr
    optimizer = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=peak)
    rate = cfg.scheduler.build(optimizer, cfg.steps).lr_lambdas[0]
    middle = peak * rate(cfg.steps // 2)
    assert cfg.steps > 1000, f"{recipe}: the full-size run, not a smoke test ({cfg.steps} steps)"
    assert abs(middle - (peak + floor) / 2) < 0.05 * (peak - floor), (
        recipe,
        cfg.policy.type,
        middle,
        peak,
        floor,
    )
    assert peak * rate(cfg.steps) == pytest.approx(floor, rel=1e-3)


def adapts_a_base(args: list[str]) -> bool:
    return any(arg.startswith(BASE_PATH) for arg in args)


@pytest.mark.parametrize("recipe", sorted(RECIPES))
def test_recipe_decays_its_learning_rate_over_its_own_steps(recipe, tmp_path):
    commands = train_commands(recipe, RECIPES[recipe], tmp_path)
    assert commands, f"{recipe} printed no lerobot-train command"
    # Validated before any output directory exists (lerobot-train refuses an existing one without --resume).
    for args in commands:
        if not adapts_a_base(args):
            check_schedule(recipe, args)
    if recipe in BASE_FEATURES:
        save_untrained_bases(commands, BASE_FEATURES[recipe])
        adapters = [args for args in train_commands(recipe, RECIPES[recipe], tmp_path) if adapts_a_base(args)]
        assert adapters, f"{recipe} adapts nothing"
        for args in adapters:
            check_schedule(recipe, args)


def test_mt10_paraphrase_training_reaches_the_policy_config_and_runs_apart(tmp_path):
    environment = {"METHODS": "detach_t1 monolithic", "SEEDS": "1000", "TRAIN_PARAPHRASES": "metaworld"}
    commands = train_commands("detach_mt10.sh", environment, tmp_path)
    assert len(commands) == 2
    for args in commands:
        cfg = draccus.parse(TrainPipelineConfig, args=args)
        assert cfg.policy.train_paraphrases == "metaworld"
        assert cfg.policy.train_paraphrases_per_batch == 2
        assert cfg.output_dir.parent.parent == tmp_path / "out" / "train_paraphrase_trained"
    failed = subprocess.run(
        ["bash", str(REPO_ROOT / "recipes" / "detach_mt10.sh")],
        env={**os.environ, **environment, "DRY_RUN": "1", "METHODS": "monolithic act", "OUT": str(tmp_path)},
        capture_output=True,
        text=True,
        check=False,
    )
    assert failed.returncode != 0 and "lerobot-train" not in failed.stdout
    assert failed.stderr.strip().splitlines()[-1].startswith("METHODS: act reads no instruction")


@pytest.mark.parametrize(("episode_length", "expected"), [(None, 500), ("200", 200)])
def test_mt10_pixel_runs_download_nothing_and_evaluate_the_env_the_recipe_configures(
    episode_length, expected, tmp_path
):
    environment = {"OBS": "pixels", "METHODS": "monolithic act", "SEEDS": "1000", "TASKS": "reach-v3,push-v3"}
    if episode_length:
        environment["EPISODE_LENGTH"] = episode_length
    printed = subprocess.run(
        ["bash", str(REPO_ROOT / "recipes" / "detach_mt10.sh")],
        env={
            **os.environ,
            "DRY_RUN": "1",
            "OUT": str(tmp_path),
            "RESULTS": str(tmp_path / "r"),
            **environment,
        },
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    commands = [shlex.split(line) for line in printed.splitlines()]
    trainings = [args[1:] for args in commands if args and args[0].endswith("lerobot-train")]
    evaluations = [args[1:] for args in commands if args and args[0].endswith("lerobot-eval")]
    assert len(trainings) == len(evaluations) == 2
    # No ImageNet download at run time: ACT's ResNet-18 starts from scratch, as detach's does.
    act = draccus.parse(TrainPipelineConfig, args=trainings[1]).policy
    assert act.type == "act" and act.pretrained_backbone_weights is None
    for args in evaluations:
        env_args = [
            f"--{a.removeprefix('--env.')}" for a in args if a.startswith("--env.") and "--env.type=" not in a
        ]
        env = draccus.parse(MetaworldMultitaskEnvConfig, args=env_args)
        assert (env.episode_length, env.observation_size, env.obs_type) == (expected, 64, "pixels_agent_pos")
