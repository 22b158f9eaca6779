"""A pretrained LeRobot policy of any registered type as the frozen base of an adapter policy (hyper_lora,
mt_lora).

The adapter's config embeds the base's config (`base_config`, written into its config.json) and, once the
base's weights are loaded, the base is a sub-module of the adapter policy, so its weights go into the
adapter's `model.safetensors` (`base_embedded`). A saved adapter checkpoint therefore evaluates on its own;
only fresh training reads `base_policy_path` (a checkpoint directory or a Hub repo id, whose commit is
recorded in `base_policy_revision`, so every file of the base comes from that one commit). The base's weights
load strictly (lerobot_hyper.checkpoints). The base's own processors (with the normalisation stats it was
trained with) become the adapter's processors, so observations and actions mean the same for both.
"""

import inspect
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import draccus
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import NormalizationMode, PolicyFeature
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import POLICY_PREPROCESSOR_DEFAULT_NAME
from torch import Tensor, nn

from .checkpoints import CheckpointMismatchError, StrictCheckpoints, load_weights_strictly
from .errors import ConfigError, ConfigPathError
from .finite import check_finite_batch, check_finite_loss
from .hub import local_snapshot
from .lora_targets import default_lora_targets
from .model_card import ModelCardHooks
from .optim_presets import AdamWCosinePresets
from .policy_config import FeatureShapeError, check_dataset_features, check_policy_config

CHECKPOINT_HINT = (
    "expected a LeRobot policy checkpoint directory (e.g. "
    "outputs/train/<run>/checkpoints/last/pretrained_model, "
    "holding config.json, model.safetensors and the policy_*processor.json files) or a Hub repo id "
    "(owner/name)"
)

# The files of a base checkpoint: its config, its weights (one file or shards) and its processors.
WEIGHT_PATTERNS = ["config.json", "model.safetensors", "model.safetensors.index.json", "model-*.safetensors"]
PROCESSOR_PATTERNS = ["policy_*processor*"]


def checkpoint_folder(
    path: str, revision: str | None, patterns: list[str], required: str, field_name: str = "base_policy_path"
) -> tuple[Path, str | None]:
    """(local folder, Hub commit or None) holding `patterns` of the checkpoint at `path`, which must have the
    file `required`; errors name the field."""
    snapshot = local_snapshot(path, revision, patterns, field_name, CHECKPOINT_HINT)
    if not (snapshot.folder / required).is_file():
        raise ConfigPathError(f"{field_name}='{path}' has no {required}: {CHECKPOINT_HINT}.")
    return snapshot.folder, snapshot.revision


def read_base_config(
    path: str, revision: str | None = None, field_name: str = "base_policy_path"
) -> tuple[dict[str, Any], str | None]:
    """(the base policy's config.json, its Hub commit or None), after checking that its type is registered and
    is not itself an adapter."""
    folder, revision = checkpoint_folder(path, revision, ["config.json"], "config.json", field_name)
    config = json.loads((folder / "config.json").read_text())
    policy_type = config.get("type")
    known = PreTrainedConfig.get_known_choices()
    if policy_type not in known:
        raise ConfigError(
            f"{field_name}='{path}' holds a policy of type {policy_type!r}, which is not a registered "
            "LeRobot policy "
            f"type (registered: {sorted(known)}). Install and import the plugin that defines it."
        )
    if issubclass(PreTrainedConfig.get_choice_class(policy_type), FrozenBaseConfig):
        raise ConfigError(
            f"{field_name}='{path}' is a '{policy_type}' adapter checkpoint; adapters wrap a plain policy: "
            "point at the policy it was trained on."
        )
    return config, revision


@dataclass
class FrozenBaseConfig(AdamWCosinePresets, PreTrainedConfig):
    """Fields and delegations shared by adapter policies: features, delta indices and normalisation are the
    base's."""

    # The pretrained policy to adapt: a LeRobot checkpoint directory or Hub repo id of any registered policy
    # type.
    base_policy_path: str | None = None
    # The Hub commit base_policy_path was read at (branch, tag or hash; None: the default branch, resolved and
    # recorded here by the first download; stays None for a local checkpoint).
    base_policy_revision: str | None = None
    # The base's config.json, read from base_policy_path when not given and saved inside this config. (A plain
    # dict: a nested PreTrainedConfig field would make draccus recurse through the registry of policy types.)
    base_config: dict[str, Any] | None = None
    # True once the base's weights are part of this policy's state dict (and so of its checkpoints).
    base_embedded: bool = False
    # Regex (full match) over the base's module names selecting the nn.Linear layers to adapt. None: the
    # default of the base's type (lerobot_hyper.lora_targets), written here once resolved.
    lora_target_modules: str | None = None
    # Names of base sub-modules trained along with the adapters (e.g. "model.action_head" of ACT).
    trainable_base_modules: list[str] = field(default_factory=list)

    # Octo's fine-tuning optimiser (AdamW, peak lr 3e-4, weight decay 0.01, gradient clip 1, 2k warmup steps);
    # LeRobot's cosine schedule over the paper's 100k steps, auto-scaled to --steps when shorter.
    optimizer_lr: float = 3e-4
    optimizer_betas: tuple[float, float] = (0.9, 0.999)
    optimizer_weight_decay: float = 0.01
    optimizer_grad_clip_norm: float = 1.0
    scheduler_warmup_steps: int = 2_000
    scheduler_decay_steps: int = 100_000
    scheduler_decay_lr: float = 3e-6

    def __post_init__(self):
        super().__post_init__()
        if self.base_config is None:
            if not self.base_policy_path:
                raise ConfigError(
                    f"--policy.base_policy_path is required for --policy.type={self.type}: {CHECKPOINT_HINT}."
                )
            self.base_config, self.base_policy_revision = read_base_config(
                self.base_policy_path, self.base_policy_revision
            )
        # The base's PreTrainedConfig object (an attribute, not a field: base_config is what gets saved).
        self.base = draccus.decode(PreTrainedConfig, self.base_config)
        self.base.device = self.device
        if not self.input_features:
            self.input_features = dict(self.base.input_features)
        if not self.output_features:
            self.output_features = dict(self.base.output_features)
        if self.lora_target_modules is None:
            self.lora_target_modules = default_lora_targets(self.base.type).pattern

    def validate_features(self) -> None:
        ours, base = self.action_feature, self.base.action_feature
        if ours is None or base is None or tuple(ours.shape) != tuple(base.shape):
            raise FeatureShapeError(
                f"The dataset/env action feature is {_shape(ours)} but the base '{self.base.type}' policy "
                f"outputs actions of shape {_shape(base)}: adaptation keeps the base's action space."
            )

    @property
    def normalization_mapping(self) -> dict[str, NormalizationMode]:
        return self.base.normalization_mapping

    @property
    def observation_delta_indices(self) -> list[int] | None:
        return self.base.observation_delta_indices

    @property
    def action_delta_indices(self) -> list[int] | None:
        return self.base.action_delta_indices

    @property
    def reward_delta_indices(self) -> list[int] | None:
        return self.base.reward_delta_indices


def _shape(feature: PolicyFeature | None) -> str:
    return "missing" if feature is None else str(tuple(feature.shape))


def build_base_policy(config: FrozenBaseConfig) -> PreTrainedPolicy:
    """The base policy with its pretrained weights (fresh adaptation) or as an architecture whose weights will
    be loaded from the adapter's own checkpoint (`base_embedded`). All parameters frozen."""
    policy_class = get_policy_class(config.base.type)
    if config.base_embedded:
        base = policy_class(config.base)
    else:
        base = load_base_policy(policy_class, config)
        config.base_embedded = True
    return base.requires_grad_(False)


def load_base_policy(policy_class: type[PreTrainedPolicy], config: FrozenBaseConfig) -> PreTrainedPolicy:
    """The pretrained base, loaded strictly: a weights file that does not match the base's config.json
    fails."""
    folder, _ = checkpoint_folder(
        config.base_policy_path, config.base_policy_revision, WEIGHT_PATTERNS, "config.json"
    )
    what = f"base '{config.base.type}'"
    weights = folder / "model.safetensors"
    if (
        weights.is_file()
        and policy_class.from_pretrained.__func__ is PreTrainedPolicy.from_pretrained.__func__
    ):
        base = policy_class(config.base)
        load_weights_strictly(base, weights, config.base.device, what)
        return base.to(config.base.device).eval()
    # A class with its own loader (key remapping, shards): LeRobot's strict mode.
    try:
        return policy_class.from_pretrained(folder, config=config.base, strict=True)
    except RuntimeError as err:
        raise CheckpointMismatchError(f"Cannot load {what} weights from {folder}: {err}") from err


def unfreeze_base_modules(base: nn.Module, names: list[str]) -> None:
    """Make the named base sub-modules trainable (after any adapter injection, which may freeze everything
    else)."""
    for name in names:
        try:
            module = base.get_submodule(name)
        except AttributeError as err:
            top_level = [n for n, _ in base.named_children()]
            raise ConfigError(
                f"trainable_base_modules: the base {type(base).__name__} has no sub-module '{name}' (dotted "
                "module "
                f"name; top-level modules: {top_level})."
            ) from err
        module.requires_grad_(True)


def base_processors(config: FrozenBaseConfig):
    """The base checkpoint's own pre/post-processors (and normalisation stats), moved to this policy's
    device."""
    folder, _ = checkpoint_folder(
        config.base_policy_path,
        config.base_policy_revision,
        PROCESSOR_PATTERNS,
        f"{POLICY_PREPROCESSOR_DEFAULT_NAME}.json",
    )
    return make_pre_post_processors(
        config.base,
        pretrained_path=str(folder),
        preprocessor_overrides={"device_processor": {"device": config.device}},
    )


def count_parameters(module: nn.Module, trainable_only: bool = True) -> int:
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)


class FrozenBasePolicy(ModelCardHooks, StrictCheckpoints, PreTrainedPolicy):
    """An adapter policy around a frozen base (`self.base`): construction, optimiser parameters, reset, the
    base's loss with the inputs and the loss checked for NaN / inf, and the model card's parameter count.
    Subclasses set `config_class`, `name` and `model_card_tags`, and ship `model_card_template.md` in their
    package (`lerobot_hyper.model_card`)."""

    config_class = FrozenBaseConfig  # LeRobot requires both on every subclass; the real ones override them
    name = "frozen_base"

    def __init__(self, config: FrozenBaseConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        check_policy_config(type(self), config)
        check_dataset_features(config, dataset_meta, self.name)
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.base = build_base_policy(config)

    def check_inputs(self, batch: dict[str, Tensor]) -> None:
        """NaN / inf in the observations (and actions) the base reads: the base would act or train on them."""
        check_finite_batch(batch, [*self.config.input_features, *self.config.output_features])

    def base_forward(self, batch: dict[str, Tensor], reduction: str) -> tuple[Tensor, dict | None]:
        """The base's training loss, checked; per-sample losses (reduction="none") only where the base has
        them."""
        self.check_inputs(batch)
        if reduction == "mean":
            loss, info = self.base.forward(batch)
        elif "reduction" not in inspect.signature(self.base.forward).parameters:
            raise ValueError(
                f"reduction='{reduction}': the base '{self.base.name}' policy's forward has no per-sample "
                "losses."
            )
        else:
            loss, info = self.base.forward(batch, reduction=reduction)
        return check_finite_loss(loss, self.name), info

    def get_optim_params(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]

    def reset(self) -> None:
        self.base.reset()

    def model_card_fields(self) -> dict[str, Any]:
        return {"num_trainable_parameters": count_parameters(self)}
