"""The model card of every policy type of this package, the same on LeRobot 0.4.4 and 0.7.

A card holds what LeRobot 0.7's own card holds (input and output features, the training configuration with the
LeRobot version, the dataset's episodes, frames, fps and tasks, `base_model` for adapters of a Hub model) and
what only this package knows: the method and its paper, how to cite it, the `--env.type` the policy was
trained for and the install line with the extras the checkpoint needs. Each policy package describes its
method in its `model_card_template.md` (rendered with the config and the policy's `model_card_fields()`).

How a card reaches the Hub:
- LeRobot 0.4.4's `push_model_to_hub(cfg)` (what `lerobot-train --policy.push_to_hub=true` calls) asks the
  policy for its card (`generate_model_card`): `ModelCardHooks` answers with this card.
- LeRobot 0.7 publishes with a free function that renders LeRobot's generic card from the configs and calls no
  hook of the policy. Like LeRobot's own `generate_model_card(model_cfg, cfg, dataset_meta)`,
  `generate_model_card` here renders a card from a checkpoint and its training config alone, and
  `lerobot-hyper-model-card` writes it into the checkpoint folder and, with `--policy.push_to_hub=true`,
  uploads it as the Hub repo's README.md.
"""

import importlib.metadata
import json
import logging
import sys
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from typing import Any

import jinja2
from huggingface_hub import ModelCard, ModelCardData

from lerobot_hyper.deprecated_flags import rename_deprecated_flags

DISTRIBUTION = "lerobot_policy_hyper"
TRAIN_CONFIG_NAME = "train_config.json"
# The previous release's flags of lerobot-hyper-model-card, accepted until the next one.
DEPRECATED_FLAGS = {"--push_to_hub": "--policy.push_to_hub"}


@dataclass(frozen=True)
class Method:
    name: str
    paper: str  # the paper's title


METHODS = {
    "detach": Method("DeTaCH", "DeTaCH: Decoupling Tasks and Control via a Meta-Gradient Hypernetwork"),
    "hyper_lora": Method(
        "Hyper-LoRA",
        "Efficient Domain Adaptation of Robotic Foundation Models via Hypernetwork-Generated LoRA",
    ),
    # The multi-task LoRA baseline of the Hyper-LoRA paper.
    "mt_lora": Method(
        "MT-LoRA", "Efficient Domain Adaptation of Robotic Foundation Models via Hypernetwork-Generated LoRA"
    ),
    "gen_hyprl": Method("Gen-HypRL", "Gen-HypRL"),
}
# The extra of this distribution that each env type needs.
ENV_EXTRAS = {
    "mw_multitask": "metaworld",
    "metaworld": "metaworld",
    "cheetah_vel": "cheetah_vel",
    "maniskill3": "maniskill",
    "libero": "libero",
}
# The env a dataset recorded by this package's recorders runs in, by the dataset's robot type.
ENV_OF_ROBOT_TYPE = {"sawyer": "metaworld"}


def _field(config: Any, *path: str) -> Any:
    """`config.a.b` of a config dataclass or of its JSON dict; None where a step is missing."""
    for key in path:
        if config is None:
            return None
        config = config.get(key) if isinstance(config, dict) else getattr(config, key, None)
    return config


def training_context(train_config: Any) -> dict[str, Any] | None:
    if train_config is None:
        return None
    return {
        "steps": _field(train_config, "steps"),
        "batch_size": _field(train_config, "batch_size"),
        "seed": _field(train_config, "seed"),
        "optimizer": _field(train_config, "optimizer", "type"),
        "lr": _field(train_config, "optimizer", "lr"),
        "lerobot_version": importlib.metadata.version("lerobot"),
    }


def dataset_context(dataset_meta: Any) -> dict[str, Any] | None:
    if dataset_meta is None:
        return None
    return {
        "repo_id": dataset_meta.repo_id,
        "episodes": dataset_meta.total_episodes,
        "frames": dataset_meta.total_frames,
        "fps": dataset_meta.fps,
        "tasks": [str(task) for task in dataset_meta.tasks.index],
        "robot_type": dataset_meta.robot_type,
    }


def trained_env_type(train_config: Any, dataset_meta: Any) -> str | None:
    """The env the policy was evaluated in during training, else the env of the dataset's recorder, else
    None."""
    env_type = _field(train_config, "env", "type")
    if env_type:
        return env_type
    return ENV_OF_ROBOT_TYPE.get(getattr(dataset_meta, "robot_type", None))


def required_extras(policy_config: Any, env_type: str | None) -> list[str]:
    """The extras of this distribution a user of the checkpoint installs (the env's, the offline text encoder,
    peft for mt_lora)."""
    extras = [ENV_EXTRAS[env_type]] if env_type in ENV_EXTRAS else []
    text_encoders = {
        getattr(policy_config, "text_encoder", None),
        _field(policy_config, "base", "text_encoder"),
    }
    if "minilm" in text_encoders:
        extras.append("text")
    if policy_config.type == "mt_lora":
        extras.append("peft")
    return extras


def hub_base_model(policy_config: Any) -> str | None:
    """An adapter's base checkpoint when it is a Hub repo id (the card's `base_model`), else None."""
    from lerobot_hyper.hub import is_hub_repo_id

    base = getattr(policy_config, "base_policy_path", None)
    return base if base and not Path(base).expanduser().exists() and is_hub_repo_id(base) else None


def load_dataset_meta(train_config: Any):
    """The training dataset's metadata (local root or Hub); None if it cannot be read here."""
    repo_id = _field(train_config, "dataset", "repo_id")
    if not repo_id:
        return None
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    try:
        return LeRobotDatasetMetadata(repo_id, root=_field(train_config, "dataset", "root"))
    except Exception as error:  # noqa: BLE001  a card without its dataset section rather than no card
        logging.warning(
            "The model card has no dataset section: %s's metadata could not be read (%s).", repo_id, error
        )
        return None


def generate_model_card(policy, train_config: Any = None, dataset_meta: Any = None) -> ModelCard:
    """The card of `policy` (a policy of this package), trained with `train_config` (a `TrainPipelineConfig`
    or its `train_config.json` dict) on the dataset described by `dataset_meta` (`LeRobotDatasetMetadata`)."""
    config = policy.config
    method = METHODS[config.type]
    env_type = trained_env_type(train_config, dataset_meta)
    base_model = hub_base_model(config)
    package = type(policy).__module__.rsplit(".", 1)[0]
    description = (
        jinja2.Template(
            files(package).joinpath("model_card_template.md").read_text("utf-8"),
            undefined=jinja2.StrictUndefined,
        )
        .render(config=config, **policy.model_card_fields())
        .strip()
    )
    card_data = ModelCardData(
        license=config.license or "apache-2.0",
        library_name="lerobot",
        pipeline_tag="robotics",
        tags=sorted(
            {"robotics", "lerobot", DISTRIBUTION, config.type, *policy.model_card_tags, *(config.tags or [])}
        ),
        model_name=config.type,
        datasets=_field(train_config, "dataset", "repo_id"),
        base_model=base_model,
        base_model_relation="adapter" if base_model else None,
    )
    card = ModelCard.from_template(
        card_data,
        template_str=files("lerobot_hyper").joinpath("model_card_template.md").read_text("utf-8"),
        method=method,
        description=description,
        input_features=config.input_features,
        output_features=config.output_features,
        training=training_context(train_config),
        dataset=dataset_context(dataset_meta),
        env_type=env_type,
        extras=",".join(required_extras(config, env_type)),
        repo_id=config.repo_id,
        base_model=base_model,
        package_version=importlib.metadata.version(DISTRIBUTION),
    )
    return card


class ModelCardHooks:
    """The card hooks LeRobot 0.4.4 calls on a policy (mixed into every policy of this package, before
    `PreTrainedPolicy`): `push_model_to_hub(cfg)` publishes, and asks `generate_model_card` for the card."""

    model_card_tags: tuple[str, ...] = ()

    def model_card_fields(self) -> dict[str, Any]:
        """Values the policy's `model_card_template.md` shows besides its config."""
        return {}

    def push_model_to_hub(self, cfg, *args, **kwargs):
        self._card_train_config = cfg  # the hook below is called without it
        try:
            return super().push_model_to_hub(cfg, *args, **kwargs)
        finally:
            del self._card_train_config

    def generate_model_card(self, *args, **kwargs) -> ModelCard:
        train_config = getattr(self, "_card_train_config", None)
        return generate_model_card(self, train_config, load_dataset_meta(train_config))


def read_train_config(checkpoint: Path) -> dict | None:
    path = Path(checkpoint) / TRAIN_CONFIG_NAME
    return json.loads(path.read_text()) if path.is_file() else None


def write_model_card(checkpoint: Path) -> ModelCard:
    """Render the card of the checkpoint folder `checkpoint` (a `pretrained_model` directory that
    `lerobot-train` wrote, with its `train_config.json`) and save it there as README.md."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class

    import lerobot_policy_hyper  # noqa: F401  registers the policy types

    checkpoint = Path(checkpoint)
    policy_type = PreTrainedConfig.from_pretrained(checkpoint).type
    if policy_type not in METHODS:
        raise ValueError(
            f"--policy.path={checkpoint} is a '{policy_type}' checkpoint; expected one of this package's "
            "policy types "
            f"({', '.join(METHODS)})."
        )
    policy = get_policy_class(policy_type).from_pretrained(checkpoint)
    train_config = read_train_config(checkpoint)
    card = generate_model_card(policy, train_config, load_dataset_meta(train_config))
    card.save(str(checkpoint / "README.md"))
    return card


def main(argv: list[str] | None = None) -> None:
    """`lerobot-hyper-model-card --policy.path=<pretrained_model dir> [--policy.push_to_hub=true
    [--policy.repo_id=...]]`"""
    import argparse

    parser = argparse.ArgumentParser(
        prog="lerobot-hyper-model-card",
        description="Write this package's model card into a checkpoint folder (README.md) and optionally "
        "upload it "
        "to the checkpoint's Hub repo, replacing the generic card LeRobot 0.7's lerobot-train pushes.",
    )
    parser.add_argument(
        "--policy.path",
        dest="path",
        type=Path,
        required=True,
        help="a pretrained_model directory written by lerobot-train (with its train_config.json)",
    )
    parser.add_argument(
        "--policy.push_to_hub",
        dest="push_to_hub",
        type=lambda v: v.lower() in ("1", "true", "yes"),
        default=False,
        help="upload README.md to the Hub (the flag of lerobot-train)",
    )
    parser.add_argument(
        "--policy.repo_id",
        dest="repo_id",
        default=None,
        help="the Hub repo to upload README.md to (default: the checkpoint's --policy.repo_id)",
    )
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(rename_deprecated_flags(argv, DEPRECATED_FLAGS, parser.prog))
    card = write_model_card(args.path)
    print(f"Model card written to {args.path / 'README.md'}")
    if args.push_to_hub:
        repo_id = args.repo_id or json.loads((args.path / "config.json").read_text()).get("repo_id")
        if not repo_id:
            parser.error(
                "--policy.push_to_hub=true needs --policy.repo_id=<owner/name> (the checkpoint names no "
                "repo_id)"
            )
        card.push_to_hub(repo_id, commit_message="Model card of lerobot_policy_hyper")
        print(f"Model card uploaded to https://huggingface.co/{repo_id}")
