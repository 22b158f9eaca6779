"""MT-LoRA policy: a frozen pretrained LeRobot policy with one peft LoRA on its target layers, shared by all
tasks.

The adapter is injected into the base module tree with `peft.inject_adapter_in_model`, so the policy stays a
plain LeRobot policy: LoRA and base weights are saved and loaded through the normal `model.safetensors` path,
and every CLI works unchanged. Training and acting are the base's own, with the LoRA in place.
"""

from torch import Tensor

from lerobot_hyper.batched_lora import find_lora_targets
from lerobot_hyper.extras import requires_extra
from lerobot_hyper.frozen_base import FrozenBasePolicy, unfreeze_base_modules

from .configuration_mt_lora import MtLoraConfig

with requires_extra("peft", "--policy.type=mt_lora"):
    from peft import LoraConfig, inject_adapter_in_model


class MtLoraPolicy(FrozenBasePolicy):
    config_class = MtLoraConfig
    name = "mt_lora"
    model_card_tags = ("lora", "peft")

    def __init__(self, config: MtLoraConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        super().__init__(config, dataset_meta=dataset_meta)
        # The same layers as hyper_lora's (same regex and checks), handed to peft by exact name.
        self.target_names = [t.name for t in find_lora_targets(self.base, config.lora_target_modules)]
        lora = LoraConfig(
            r=config.lora_rank,
            lora_alpha=config.lora_alpha,
            lora_dropout=config.lora_dropout,
            target_modules=self.target_names,
            bias="none",
        )
        # peft leaves only its adapters trainable, so the named base modules are unfrozen afterwards.
        inject_adapter_in_model(lora, self.base)
        unfreeze_base_modules(self.base, config.trainable_base_modules)

    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        self.check_inputs(batch)
        return self.base.predict_action_chunk(batch, **kwargs)

    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        self.check_inputs(batch)
        return self.base.select_action(batch, **kwargs)

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict | None]:
        return self.base_forward(batch, reduction)

    def model_card_fields(self) -> dict:
        return {**super().model_card_fields(), "num_targets": len(self.target_names)}
