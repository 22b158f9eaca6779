"""Default LoRA target layers per LeRobot policy type: the MLP layers of every transformer block, as in
Hyper-LoRA.

Each regex fully matches module names of the policy (`PreTrainedPolicy.named_modules()`); its `layer` group
names the transformer block (one layer-index token per block), its `kind` group the layer within the block
(one output head per kind). `batch_axis` is the axis of the samples in the inputs of those layers.

A base whose adapted layers run once per distinct instruction rather than per sample (DeTaCH's hypernetwork)
implements `PerInstructionBase`: the adapters then know which method to route by instruction and which caches
to drop, from the base's own declaration rather than from names kept here.
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

from .errors import ConfigError


@dataclass(frozen=True)
class LoRATargetDefaults:
    pattern: str
    batch_axis: int = 0


@runtime_checkable
class PerInstructionBase(Protocol):
    """A base policy that runs its adapted layers once per distinct instruction.

    `instruction_method` is the method itself (its first argument: a list of distinct instructions) through
    which those layers run; a class declares it by reference (`instruction_method = generate_weights`), so
    renaming the method without the declaration fails when the class is defined. `clear_generated_caches`
    drops whatever the base keeps per instruction, computed with adapters that are stale once they change.
    """

    instruction_method: ClassVar[Callable]

    def clear_generated_caches(self) -> None: ...


_GATED_MLP = r"(?P<kind>gate_proj|up_proj|down_proj)"

DEFAULT_LORA_TARGETS = {
    # The feed-forward layers (linear1, linear2) of every ACT encoder and decoder layer. Both stacks run
    # sequence-first (S, B, D). The VAE encoder only runs in training (the latent is zero at inference): left
    # out.
    "act": LoRATargetDefaults(
        pattern=r"model\.(?P<layer>(encoder|decoder)\.layers\.\d+)\.(?P<kind>linear1|linear2)",
        batch_axis=1,
    ),
    # DeTaCH generates all weights of its MLP policy (no nn.Linear to adapt there) and its ResNet has no
    # linear layer; its transformer blocks are in the hypernetwork: the feed-forward layers of the WIN decoder
    # layers and of the cross-attention blocks of every refinement step. The hypernetwork runs once per
    # distinct instruction (generate_weights), so the adapters steer which policy weights are generated.
    "detach": LoRATargetDefaults(
        pattern=(
            r"hypernetwork\.(?P<layer>initial\.decoder\.layers\.\d+|steps\.\d+\.\w+)"
            r"\.(?P<kind>linear1|linear2|ffn\.0|ffn\.2)"
        ),
    ),
    # The gated MLPs of every SmolVLM text layer and action-expert layer.
    "smolvla": LoRATargetDefaults(
        pattern=(
            r"model\.vlm_with_expert\.(?P<layer>(vlm\.model\.text_model|lm_expert)"
            rf"\.layers\.\d+)\.mlp\.{_GATED_MLP}"
        ),
    ),
    # The gated MLPs of every PaliGemma language layer and Gemma action-expert layer.
    **{
        pi_type: LoRATargetDefaults(
            pattern=(
                r"model\.paligemma_with_expert\."
                r"(?P<layer>(paligemma\.(model\.)?language_model|gemma_expert\.model)"
                rf"\.layers\.\d+)\.mlp\.{_GATED_MLP}"
            ),
        )
        for pi_type in ("pi0", "pi05")
    },
}


def default_lora_targets(policy_type: str, field_name: str = "lora_target_modules") -> LoRATargetDefaults:
    if policy_type not in DEFAULT_LORA_TARGETS:
        raise ConfigError(
            f"There is no default {field_name} for base policy type '{policy_type}' (defaults exist for "
            f"{sorted(DEFAULT_LORA_TARGETS)}): pass --policy.{field_name}=<regex over its nn.Linear module "
            "names>, "
            "and --policy.lora_batch_axis if those layers take sequence-first inputs."
        )
    return DEFAULT_LORA_TARGETS[policy_type]
