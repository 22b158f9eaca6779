"""Configuration of Hyper-LoRA: a hypernetwork generates per-instruction LoRA for a frozen pretrained LeRobot
policy.

Defaults follow the paper (../shared/papers/hyper-lora.txt, §3.2, §4.1, Appendix 5.3): rank-4 LoRA on the MLP
layers of every transformer block, a context embedding of 128, an MLP context encoder of 2 layers with hidden
size 128 or a Transformer of 2 layers, 4 heads and MLP hidden size 256, dropout 0.1 on the context embedding,
and the scale alpha of `h = W x + alpha W_up W_down x` (§2.2). The base policy, its features and its
processors come from `base_policy_path` (lerobot_hyper.frozen_base).
"""

from dataclasses import dataclass

from lerobot.configs.policies import PreTrainedConfig

from lerobot_hyper.errors import ConfigError
from lerobot_hyper.frozen_base import FrozenBaseConfig
from lerobot_hyper.lora_targets import DEFAULT_LORA_TARGETS
from lerobot_hyper.text_encoders import DEFAULT_TEXT_ENCODER

from .hypernetwork_hyper_lora import CONTEXT_ENCODERS


@PreTrainedConfig.register_subclass("hyper_lora")
@dataclass
class HyperLoraConfig(FrozenBaseConfig):
    # Axis of the samples in the inputs of the adapted layers. None: the base type's default (1 for ACT's
    # sequence-first transformer, else 0).
    lora_batch_axis: int | None = None
    # Rank of the generated W_down (r, in) / W_up (out, r); the update is h = W x + lora_alpha * W_up W_down x
    # (paper §2.2: alpha multiplies directly, it is not divided by the rank as in peft).
    lora_rank: int = 4
    lora_alpha: float = 1.0

    # Frozen text encoder: a transformers id or local path, or "minilm" for the offline all-MiniLM-L6-v2.
    text_encoder: str = DEFAULT_TEXT_ENCODER
    text_max_length: int = 32
    # The Hub commit of the text encoder; None: the default branch, resolved and recorded here at
    # construction.
    text_encoder_revision: str | None = None

    # Hypernetwork: context encoder "transformer" or "mlp", context embedding size, dropout on it.
    context_encoder: str = "transformer"
    context_dim: int = 128
    context_dropout: float = 0.1
    mlp_hidden_dim: int = 128
    transformer_num_layers: int = 2
    transformer_num_heads: int = 4
    transformer_ffn_dim: int = 256

    def __post_init__(self):
        super().__post_init__()
        if self.context_encoder not in CONTEXT_ENCODERS:
            raise ConfigError(
                f"context_encoder='{self.context_encoder}': expected one of {CONTEXT_ENCODERS}."
            )
        if self.context_dim % self.transformer_num_heads:
            raise ConfigError(
                f"context_dim={self.context_dim} must be divisible by transformer_num_heads="
                f"{self.transformer_num_heads}."
            )
        if not 0.0 <= self.context_dropout < 1.0:
            raise ConfigError(f"context_dropout={self.context_dropout} must be in [0, 1).")
        if self.lora_rank < 1:
            raise ConfigError(f"lora_rank={self.lora_rank} must be >= 1.")
        if self.lora_batch_axis is None:
            defaults = DEFAULT_LORA_TARGETS.get(self.base.type)
            self.lora_batch_axis = defaults.batch_axis if defaults else 0
