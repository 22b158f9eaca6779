"""LeRobot optimiser and scheduler presets shared by this project's policy configs."""

from lerobot.optim.optimizers import AdamWConfig
from lerobot.optim.schedulers import CosineDecayWithWarmupSchedulerConfig


class AdamWCosinePresets:
    """`get_optimizer_preset` / `get_scheduler_preset` of a config whose fields `optimizer_lr`,
    `optimizer_betas`, `optimizer_weight_decay`, `optimizer_grad_clip_norm`, `scheduler_warmup_steps`,
    `scheduler_decay_steps` and `scheduler_decay_lr` choose AdamW and LeRobot's cosine decay with warm-up
    (auto-scaled to a shorter --steps).
    """

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> CosineDecayWithWarmupSchedulerConfig:
        return CosineDecayWithWarmupSchedulerConfig(
            peak_lr=self.optimizer_lr,
            decay_lr=self.scheduler_decay_lr,
            num_warmup_steps=self.scheduler_warmup_steps,
            num_decay_steps=self.scheduler_decay_steps,
        )
