"""MT-LoRA policy: a frozen pretrained LeRobot policy with one peft LoRA on its target layers, shared by all tasks.

The adapter is injected into the base module tree with `peft.inject_adapter_in_model`, so the policy stays a plain
LeRobot policy: LoRA and base weights are saved and loaded through the normal `model.safetensors` path, and every
CLI works unchanged. Training and acting are the base's own, with the LoRA in place.
"""

from importlib.resources import files

from huggingface_hub import ModelCard, ModelCardData
from peft import LoraConfig, inject_adapter_in_model
from torch import Tensor, nn

from lerobot.policies.pretrained import PreTrainedPolicy

from lerobot_hyper.batched_lora import find_lora_targets
from lerobot_hyper.frozen_base import base_forward, build_base_policy, count_parameters, unfreeze_base_modules

from .configuration_mt_lora import MtLoraConfig


class MtLoraPolicy(PreTrainedPolicy):
    config_class = MtLoraConfig
    name = "mt_lora"

    def __init__(self, config: MtLoraConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        if not isinstance(config, MtLoraConfig):
            raise TypeError(
                f"MtLoraPolicy needs an MtLoraConfig, got {type(config).__name__} (type "
                f"'{getattr(config, 'type', '?')}'): --policy.path must point at an mt_lora checkpoint."
            )
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.base = build_base_policy(config)
        # The same layers as hyper_lora's (same regex and checks), handed to peft by exact name.
        self.target_names = [t.name for t in find_lora_targets(self.base, config.lora_target_modules)]
        lora = LoraConfig(
            r=config.lora_rank, lora_alpha=config.lora_alpha, lora_dropout=config.lora_dropout,
            target_modules=self.target_names, bias="none",
        )
        # peft leaves only its adapters trainable, so the named base modules are unfrozen afterwards.
        inject_adapter_in_model(lora, self.base)
        unfreeze_base_modules(self.base, config.trainable_base_modules)

    def get_optim_params(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]

    def reset(self) -> None:
        self.base.reset()

    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.base.predict_action_chunk(batch, **kwargs)

    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.base.select_action(batch, **kwargs)

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict | None]:
        return base_forward(self.base, batch, reduction)

    def generate_model_card(self, dataset_repo_id: str, model_type: str, license: str | None, tags, *args, **kwargs):
        card_data = ModelCardData(
            license=license or "apache-2.0",
            library_name="lerobot",
            pipeline_tag="robotics",
            tags=sorted(set(tags or []) | {"robotics", "lerobot", "lora", "peft", model_type}),
            model_name=model_type,
            datasets=dataset_repo_id,
        )
        template = files("lerobot_policy_hyper.mt_lora").joinpath("model_card_template.md").read_text("utf-8")
        return ModelCard.from_template(
            card_data, template_str=template, config=self.config, dataset_repo_id=dataset_repo_id,
            num_targets=len(self.target_names), num_trainable_parameters=count_parameters(self),
        )
