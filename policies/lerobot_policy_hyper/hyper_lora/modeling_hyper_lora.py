"""Hyper-LoRA policy: a frozen pretrained LeRobot policy whose target layers get LoRA generated from the
instruction.

Training: per batch, the hypernetwork generates W_down / W_up once per distinct instruction, and every
sample's pass through the frozen base adds its own instruction's low-rank update (lerobot_hyper.batched_lora);
the loss is the base's own. Acting: adapters are generated once per instruction and cached; `select_action` is
the base's, with the adapters applied.
"""

from collections.abc import Callable

import torch
from torch import Tensor

from lerobot_hyper.batched_lora import BatchedLoRA, LowRankAdapters, find_lora_targets
from lerobot_hyper.frozen_base import FrozenBasePolicy, unfreeze_base_modules
from lerobot_hyper.instruction_cache import (
    GeneratedCache,
    TextFeatureCache,
    parameters_fingerprint,
    unique_instructions,
)
from lerobot_hyper.lora_targets import PerInstructionBase
from lerobot_hyper.text_encoders import FrozenTextEncoder

from .configuration_hyper_lora import HyperLoraConfig
from .hypernetwork_hyper_lora import HyperLoraHypernetwork

TASK = "task"
LowRank = tuple[dict[str, Tensor], dict[str, Tensor]]


class HyperLoraPolicy(FrozenBasePolicy):
    config_class = HyperLoraConfig
    name = "hyper_lora"
    model_card_tags = ("hypernetwork", "lora")

    def __init__(self, config: HyperLoraConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config, dataset_meta=dataset_meta)
        unfreeze_base_modules(self.base, config.trainable_base_modules)
        self.targets = find_lora_targets(self.base, config.lora_target_modules)
        self.lora = BatchedLoRA(self.base, self.targets, config.lora_batch_axis)
        if isinstance(self.base, PerInstructionBase):
            self.lora.route_instruction_method(self.base, type(self.base).instruction_method)
        encoder = FrozenTextEncoder(config.text_encoder, config.text_max_length, config.text_encoder_revision)
        config.text_encoder_revision = encoder.revision
        self.text_features = TextFeatureCache(lambda: encoder)
        self.hypernetwork = HyperLoraHypernetwork(
            self.targets,
            encoder.dim,
            config.context_encoder,
            config.context_dim,
            config.lora_rank,
            config.context_dropout,
            config.mlp_hidden_dim,
            config.transformer_num_layers,
            config.transformer_num_heads,
            config.transformer_ffn_dim,
        )
        self._generated = GeneratedCache()
        self._base_caches_fingerprint: tuple[int, ...] | None = None

    # ---- adapters ------------------------------------------------------------------------------------------
    def generate_adapters(self, instructions: list[str]) -> LowRank:
        """W_down (U, r, in) and W_up (U, out, r) per target for distinct instructions, differentiable."""
        device = next(self.hypernetwork.parameters()).device
        return self.hypernetwork(self.text_features(instructions, device))

    def _adapters(
        self, batch: dict[str, Tensor], low_rank_of: Callable[[list[str]], LowRank]
    ) -> LowRankAdapters:
        instructions, sample_index = unique_instructions(batch.get(TASK))
        down, up = low_rank_of(instructions)
        device = next(iter(down.values())).device
        return LowRankAdapters(down, up, instructions, sample_index.to(device), self.config.lora_alpha)

    def cached_adapters(self, instructions: list[str]) -> LowRank:
        """Inference path: each instruction's adapters from the cache, stacked for the distinct
        instructions."""
        self._drop_stale_base_caches()
        per_instruction = [
            self._generated.get_or_create(
                self.hypernetwork, text, lambda text=text: self.generate_adapters([text])
            )
            for text in instructions
        ]
        if len(per_instruction) == 1:
            return per_instruction[0]
        down = {name: torch.cat([d[name] for d, _ in per_instruction]) for name in per_instruction[0][0]}
        up = {name: torch.cat([u[name] for _, u in per_instruction]) for name in per_instruction[0][1]}
        return down, up

    def _drop_stale_base_caches(self) -> None:
        """A base that caches per-instruction results (DeTaCH's generated weights) computed them with adapters
        that are stale once the hypernetwork has changed."""
        fingerprint = parameters_fingerprint(self.hypernetwork)
        if fingerprint != self._base_caches_fingerprint:
            if isinstance(self.base, PerInstructionBase):
                self.base.clear_generated_caches()
            self._base_caches_fingerprint = fingerprint

    # ---- acting --------------------------------------------------------------------------------------------
    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        self.eval()
        self.check_inputs(batch)
        with self.lora.applied(self._adapters(batch, self.cached_adapters)):
            return self.base.predict_action_chunk(batch, **kwargs)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        self.eval()
        self.check_inputs(batch)
        with self.lora.applied(self._adapters(batch, self.cached_adapters)):
            return self.base.select_action(batch, **kwargs)

    # ---- training ------------------------------------------------------------------------------------------
    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        adapters = self._adapters(batch, self.generate_adapters)
        with self.lora.applied(adapters):
            loss, info = self.base_forward(batch, reduction)
        return loss, {**(info or {}), "n_instructions": adapters.num_adapters}

    # ---- Hub -----------------------------------------------------------------------------------------------
    def model_card_fields(self) -> dict:
        layers = max(t.layer for t in self.targets) + 1
        return {**super().model_card_fields(), "num_targets": len(self.targets), "num_layers": layers}
