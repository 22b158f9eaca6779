"""DeTaCH policy: language generates the weights of a visuomotor MLP that sees observations only.

Training: per batch, text features and target weights are computed once per distinct instruction, then each
sample runs its instruction's MLP (grouped batched matmul); with `train_paraphrases`, each sample's
instruction is first replaced by a random paraphrase from its pool (the paper's language-variation protocol).
Acting: weights are generated once per instruction and cached ("generate once, act many"); `select_action`
runs the observation encoder and the target MLP only.
"""

from collections import deque

import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION
from torch import Tensor, nn

from lerobot_hyper.checkpoints import StrictCheckpoints
from lerobot_hyper.finite import check_finite, check_finite_loss
from lerobot_hyper.instruction_cache import GeneratedCache, TextFeatureCache, unique_instructions
from lerobot_hyper.instruction_chunks import generate_in_chunks
from lerobot_hyper.lora_targets import DEFAULT_LORA_TARGETS
from lerobot_hyper.model_card import ModelCardHooks
from lerobot_hyper.observation_encoder import ObservationEncoder
from lerobot_hyper.paraphrases import ParaphraseSampler, load_paraphrase_set
from lerobot_hyper.policy_config import check_dataset_features, check_policy_config
from lerobot_hyper.target_mlp import GeneratedWeights, MLPShape, run_target_mlp
from lerobot_hyper.text_encoders import FrozenTextEncoder

from .configuration_detach import DetachConfig
from .hypernetwork_detach import DetachHypernetwork, HyperZeroGenerator, MonolithicWeights

TASK = "task"
ACTION_IS_PAD = f"{ACTION}_is_pad"
TRAIN_PARAPHRASES_FIELD = "--policy.train_paraphrases"


class DetachPolicy(ModelCardHooks, StrictCheckpoints, PreTrainedPolicy):
    config_class = DetachConfig
    name = "detach"
    model_card_tags = ("hypernetwork",)

    def __init__(self, config: DetachConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        check_policy_config(type(self), config)
        check_dataset_features(config, dataset_meta, self.name)
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.observation_encoder = ObservationEncoder(
            config.input_features,
            config.image_size,
            config.vision_backbone,
            config.pretrained_backbone_weights,
            config.use_group_norm,
        )
        self.action_dim = config.action_feature.shape[0]
        encoder = FrozenTextEncoder(config.text_encoder, config.text_max_length, config.text_encoder_revision)
        config.text_encoder_revision = encoder.revision
        self.text_features = TextFeatureCache(lambda: encoder)
        # The monolithic baseline reads the pooled instruction embedding as an input of its MLP.
        self.instruction_as_input = config.hypernetwork == "monolithic"
        self.target_shape = MLPShape.build(
            self.observation_encoder.feature_dim + (encoder.dim if self.instruction_as_input else 0),
            config.target_hidden_dim,
            config.target_num_hidden_layers,
            config.chunk_size * self.action_dim,
        )
        self.hypernetwork = self._build_hypernetwork(encoder.dim)
        # Tuned target weights of adapted instructions (filled by lerobot-hyper-adapt, restored by load).
        self.adapted_weights = nn.ModuleList(
            nn.ParameterList(torch.zeros(1, fan_out, fan_in + 1) for fan_in, fan_out in self._layer_sizes())
            for _ in config.adapted_instructions
        )
        self.adapted_weights.requires_grad_(False)
        self._generated = GeneratedCache()
        # Built at the first training step (or here, to check a training dataset's instructions before
        # training starts), so that acting from a checkpoint never needs its paraphrase file.
        self._paraphrase_sampler: ParaphraseSampler | None = None
        if config.train_paraphrases is not None and dataset_meta is not None:
            for instruction in dataset_meta.tasks.index:
                self.paraphrase_sampler.paraphrases.training_pool(instruction, TRAIN_PARAPHRASES_FIELD)
        self.reset()

    def _layer_sizes(self) -> list[tuple[int, int]]:
        return [self.target_shape.layer(i) for i in range(self.target_shape.num_layers)]

    def _build_hypernetwork(self, text_dim: int) -> nn.Module:
        if self.config.hypernetwork == "monolithic":
            return MonolithicWeights(self.target_shape)
        if self.config.hypernetwork == "hyperzero":
            return HyperZeroGenerator(self.config, self.target_shape, text_dim)
        return DetachHypernetwork(self.config, self.target_shape, text_dim)

    @property
    def paraphrase_sampler(self) -> ParaphraseSampler | None:
        """Draws the training paraphrases (None without `train_paraphrases`)."""
        if self._paraphrase_sampler is None and self.config.train_paraphrases is not None:
            paraphrases = load_paraphrase_set(self.config.train_paraphrases, TRAIN_PARAPHRASES_FIELD)
            self._paraphrase_sampler = ParaphraseSampler(
                paraphrases, TRAIN_PARAPHRASES_FIELD, self.config.train_paraphrases_per_batch
            )
        return self._paraphrase_sampler

    def get_optim_params(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]

    def reset(self) -> None:
        self._action_queue: deque[Tensor] = deque(maxlen=self.config.n_action_steps)

    # ---- weights -------------------------------------------------------------------------------------------
    def generate_weights(self, instructions: list[str]) -> GeneratedWeights:
        """Target weights for distinct instructions, (U, out, in + 1) per layer, differentiable (the
        monolithic baseline: its one shared set, (1, out, in + 1))."""
        text = self.text_features(instructions, self._device)
        if self.instruction_as_input:
            return self.hypernetwork(text)  # one shared set: nothing is generated per instruction
        return generate_in_chunks(self.hypernetwork, text, self.config.max_instructions_per_chunk)

    # PerInstructionBase (lerobot_hyper.lora_targets): adapters on the hypernetwork run through this method.
    instruction_method = generate_weights

    def clear_generated_caches(self) -> None:
        """Drop the weights generated per instruction (adapted ones stay: they are the policy's state)."""
        self._generated.clear()

    @property
    def _device(self) -> torch.device:
        return next(self.hypernetwork.parameters()).device

    def set_adapted_weights(self, instruction: str, weights: GeneratedWeights) -> None:
        """Store tuned target weights for `instruction`; they replace generated ones from now on."""
        if instruction not in self.config.adapted_instructions:
            self.config.adapted_instructions.append(instruction)
            self.adapted_weights.append(nn.ParameterList(torch.zeros_like(w) for w in weights))
            self.adapted_weights.requires_grad_(False)
        slot = self.adapted_weights[self.config.adapted_instructions.index(instruction)]
        with torch.no_grad():
            for stored, new in zip(slot, weights, strict=True):
                stored.copy_(new.detach())
        self._generated.clear()

    def _weights_for(self, instruction: str) -> GeneratedWeights:
        if instruction in self.config.adapted_instructions:
            return list(self.adapted_weights[self.config.adapted_instructions.index(instruction)])
        with torch.no_grad():
            return self._generated.get_or_create(
                self.hypernetwork, instruction, lambda: self.generate_weights([instruction])
            )

    def cached_weights(self, instructions: list[str]) -> GeneratedWeights:
        """Inference path: per-instruction weights from the cache, stacked for the distinct instructions."""
        per_instruction = [self._weights_for(text) for text in instructions]
        if len(per_instruction) == 1:
            return per_instruction[0]
        return [torch.cat(layer, dim=0) for layer in zip(*per_instruction, strict=True)]

    @torch.no_grad()
    def observation_mlp_weights(self, instructions: list[str]) -> GeneratedWeights:
        """Per instruction, the weights of the MLP from observation features to actions that the policy acts
        with, (U, out, in + 1) per layer: the generated (or adapted) ones. The monolithic baseline reads the
        instruction as extra inputs of one shared MLP; for a fixed instruction those inputs are constant, so
        its MLP on the observation is the shared one with the instruction's columns folded into the first
        layer's bias (b_1 + W_1,text e_l), the only weights that differ between instructions."""
        weights = self.cached_weights(instructions)
        if not self.instruction_as_input:
            return weights
        obs_dim = self.observation_encoder.feature_dim
        text = self.text_features(instructions, self._device).pooled()
        first = weights[0]
        bias = first[..., -1] + torch.einsum("uod,ud->uo", first[..., obs_dim:-1], text)
        return [torch.cat([first[..., :obs_dim], bias.unsqueeze(-1)], dim=-1), *weights[1:]]

    # ---- acting --------------------------------------------------------------------------------------------
    def action_chunk(
        self, batch: dict[str, Tensor], weights: GeneratedWeights, instructions: list[str], group: Tensor
    ) -> Tensor:
        """(B, chunk_size, action_dim): sample k runs the target MLP `weights[group[k]]` on its
        observation."""
        features = self.observation_encoder(batch)
        if self.instruction_as_input:
            instruction = self.text_features(instructions, features.device).pooled()
            features = torch.cat([features, instruction[group.to(features.device)]], dim=-1)
        out = run_target_mlp(features, weights, group.to(features.device), self.config.target_activation)
        return out.view(features.shape[0], self.config.chunk_size, self.action_dim)

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        if self.training:  # eval() walks every module: only when needed, it runs at every control step
            self.eval()
        instructions, group = unique_instructions(batch.get(TASK))
        return self.action_chunk(batch, self.cached_weights(instructions), instructions, group)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        if self.training:
            self.eval()
        if len(self._action_queue) == 0:
            actions = self.predict_action_chunk(batch)[:, : self.config.n_action_steps]
            self._action_queue.extend(actions.transpose(0, 1))
        return self._action_queue.popleft()

    # ---- training ------------------------------------------------------------------------------------------
    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        instructions, group = unique_instructions(batch.get(TASK))
        # Only while its own weights learn: as the frozen base of an adapter policy (hyper_lora), whose
        # adapters follow the batch's instructions, it keeps them.
        learning = self.training and any(p.requires_grad for p in self.hypernetwork.parameters())
        if learning and self.paraphrase_sampler is not None:
            instructions, group = unique_instructions(self.paraphrase_sampler(instructions, group))
        predicted = self.action_chunk(batch, self.generate_weights(instructions), instructions, group)
        per_sample = check_finite_loss(action_loss(predicted, batch, self.config.loss), self.name)
        loss = per_sample if reduction == "none" else per_sample.mean()
        return loss, {
            f"{self.config.loss}_loss": float(per_sample.mean().detach()),
            "n_instructions": len(instructions),
        }

    # ---- Hub and LeRobot's PEFT flow
    # ------------------------------------------------------------------------
    def model_card_fields(self) -> dict:
        return {"num_generated_parameters": self.target_shape.num_parameters}

    def _get_default_peft_targets(self) -> dict:
        """LeRobot's `--peft` flow (`lerobot-train --policy.path=<detach checkpoint>
        --peft.method_type=LORA`): LoRA on the feed-forward layers of the hypernetwork, the layers Hyper-LoRA
        adapts on a detach base."""
        return {"target_modules": DEFAULT_LORA_TARGETS[self.name].pattern, "modules_to_save": []}


def action_loss(predicted: Tensor, batch: dict[str, Tensor], kind: str) -> Tensor:
    """Per-sample behaviour-cloning loss over the chunk, ignoring padded steps past the episode end."""
    if ACTION not in batch:
        raise KeyError(
            f"The training batch has no '{ACTION}'; detach learns from demonstrations with actions."
        )
    target = batch[ACTION]
    check_finite(ACTION, target, "actions")
    if target.dim() == 2:  # chunk_size 1: the dataset gives each frame's action without a chunk axis
        target = target.unsqueeze(1)
    if target.shape != predicted.shape:
        raise ValueError(
            f"'{ACTION}' has shape {tuple(target.shape)}, expected {tuple(predicted.shape)} "
            "(batch, chunk_size, action_dim): check --policy.chunk_size and the dataset's action feature."
        )
    error = F.mse_loss(predicted, target, reduction="none") if kind == "mse" else (predicted - target).abs()
    if ACTION_IS_PAD in batch:
        valid = (~batch[ACTION_IS_PAD]).unsqueeze(-1).to(error.dtype)
        return (error * valid).sum(dim=(1, 2)) / (valid.sum(dim=(1, 2)) * error.shape[-1]).clamp_min(1.0)
    return error.mean(dim=(1, 2))
