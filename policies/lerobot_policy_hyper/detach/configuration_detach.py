"""Configuration of DeTaCH (Decoupling Tasks and Control via a meta-gradient Hypernetwork).

Defaults follow the paper (../shared/papers/detach.txt, §3.2, Appendix A.4, A.7.2, A.9): a frozen T5-small
text encoder, a ResNet-18 visual encoder per camera, a 5-hidden-layer MLP target policy of width 320 (~0.57M
generated parameters), a 4-layer Weight Initialisation Network and T=3 refinement steps with 128-d tokens and
4 heads, AdamW at 1e-4 with weight decay 1e-4 and a cosine schedule.
"""

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode

from lerobot_hyper.errors import ConfigError
from lerobot_hyper.optim_presets import AdamWCosinePresets
from lerobot_hyper.target_mlp import ACTIVATIONS
from lerobot_hyper.text_encoders import DEFAULT_TEXT_ENCODER

# "detach": WIN + refinement; "hyperzero": a direct MLP generator (the simple hypernetwork baseline);
# "monolithic": no hypernetwork, one shared MLP whose input is [observation features ; pooled instruction
# embedding].
HYPERNETWORKS = ("detach", "hyperzero", "monolithic")
# tau_0 of the refinement steps (hypernetwork_detach.RefinementStep).
INPUT_ACTIVATIONS = ("algorithm1", "input_neurons")


@PreTrainedConfig.register_subclass("detach")
@dataclass
class DetachConfig(AdamWCosinePresets, PreTrainedConfig):
    # Inputs / outputs
    n_obs_steps: int = 1
    chunk_size: int = 10
    n_action_steps: int = 10
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.MEAN_STD,
            "STATE": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,
        }
    )

    # Observation encoder (trained with the hypernetwork; sees observations only, never language)
    # Cameras to use, by feature key (e.g. ["observation.images.image"], the agent view only, as the paper's
    # clean protocol); None: every camera of the dataset / env.
    camera_keys: list[str] | None = None
    image_size: int = 128
    vision_backbone: str = "resnet18"
    # e.g. "ResNet18_Weights.IMAGENET1K_V1" (downloads once; the paper uses ImageNet weights). None: from
    # scratch.
    pretrained_backbone_weights: str | None = None
    # GroupNorm instead of BatchNorm when training from scratch (as LeRobot's Diffusion Policy does).
    use_group_norm: bool = True

    # Frozen text encoder: a transformers id or local path, or "minilm" for the offline all-MiniLM-L6-v2.
    text_encoder: str = DEFAULT_TEXT_ENCODER
    text_max_length: int = 32
    # The Hub commit of the text encoder; None: the default branch, resolved and recorded here at
    # construction.
    text_encoder_revision: str | None = None

    # Target policy: an MLP from observation features to an action chunk; all of its weights are generated.
    target_hidden_dim: int = 320
    target_num_hidden_layers: int = 5
    target_activation: str = "relu"

    # Hypernetwork: one of HYPERNETWORKS.
    hypernetwork: str = "detach"
    use_win: bool = True  # False: learned shared initial weights (the paper's "w/o WIN" ablation)
    num_refinement_steps: int = 3  # 0: WIN only (the paper's "WIN only" ablation)
    # tau_0: "algorithm1" = CrossAttn(e_l, omega_1, learnable) as in the paper's Algorithm 1; "input_neurons"
    # = one learned query per input neuron attending to the instruction.
    input_activation: str = "algorithm1"
    token_dim: int = 128
    num_heads: int = 4
    win_num_layers: int = 4
    ffn_mult: int = 2
    hyperzero_hidden_dim: int = 48
    hyperzero_num_layers: int = 5
    # Training generates the batch's distinct instructions in chunks of at most this many, each under
    # activation checkpointing, so memory stays bounded however many instructions a batch holds (None: one
    # chunk).
    max_instructions_per_chunk: int | None = 8

    # Instructions whose target weights were tuned by `lerobot-hyper-adapt`; their weights are stored in the
    # checkpoint and used instead of generated ones.
    adapted_instructions: list[str] = field(default_factory=list)

    # Language variation (paper Sec. 4.4, App. A.7.1): a paraphrase set, by name ("metaworld": the MT50
    # tasks) or as a JSON file (format: lerobot_hyper/paraphrases.py). Training replaces each sample's
    # instruction by a paraphrase drawn from its pool (the instruction and its training paraphrases); acting
    # never paraphrases. None: off.
    train_paraphrases: str | None = None
    # At most this many distinct paraphrases of each instruction per training batch; None: an independent
    # draw per sample (the paper's protocol). Weights are generated once per distinct string: this bounds it.
    train_paraphrases_per_batch: int | None = None

    # Training
    loss: str = "mse"  # Eq. 1 of the paper; "l1" as in ACT
    optimizer_lr: float = 1e-4
    optimizer_betas: tuple[float, float] = (0.9, 0.999)
    optimizer_weight_decay: float = 1e-4
    optimizer_grad_clip_norm: float = 10.0
    scheduler_warmup_steps: int = 0
    scheduler_decay_steps: int = 100_000
    scheduler_decay_lr: float = 1e-6

    def __post_init__(self):
        super().__post_init__()
        if self.n_action_steps > self.chunk_size:
            raise ConfigError(
                f"n_action_steps={self.n_action_steps} must be <= chunk_size={self.chunk_size}."
            )
        if self.n_obs_steps != 1:
            raise ConfigError(
                f"n_obs_steps={self.n_obs_steps}: detach uses the current observation only (1)."
            )
        if self.hypernetwork not in HYPERNETWORKS:
            raise ConfigError(f"hypernetwork='{self.hypernetwork}': expected one of {HYPERNETWORKS}.")
        if self.target_activation not in ACTIVATIONS:
            raise ConfigError(
                f"target_activation='{self.target_activation}': expected one of {sorted(ACTIVATIONS)}."
            )
        if self.loss not in ("mse", "l1"):
            raise ConfigError(f"loss='{self.loss}': expected 'mse' or 'l1'.")
        if self.num_refinement_steps < 0:
            raise ConfigError(f"num_refinement_steps={self.num_refinement_steps} must be >= 0.")
        if self.token_dim % self.num_heads:
            raise ConfigError(f"token_dim={self.token_dim} must be divisible by num_heads={self.num_heads}.")
        if self.input_activation not in INPUT_ACTIVATIONS:
            raise ConfigError(
                f"input_activation='{self.input_activation}': expected one of {INPUT_ACTIVATIONS}."
            )
        if self.hypernetwork != "detach" and not self.use_win:
            raise ConfigError("use_win=false is an ablation of hypernetwork='detach' only.")
        if self.max_instructions_per_chunk is not None and self.max_instructions_per_chunk < 1:
            raise ConfigError(
                f"max_instructions_per_chunk={self.max_instructions_per_chunk} must be >= 1 (or None: one "
                "chunk)."
            )
        if not self.use_win and self.num_refinement_steps == 0:
            raise ConfigError(
                "use_win=false with num_refinement_steps=0 would ignore the instruction entirely."
            )
        if self.train_paraphrases_per_batch is not None:
            if self.train_paraphrases is None:
                raise ConfigError(
                    "train_paraphrases_per_batch needs train_paraphrases (a paraphrase set to draw from)."
                )
            if self.train_paraphrases_per_batch < 1:
                raise ConfigError(
                    f"train_paraphrases_per_batch={self.train_paraphrases_per_batch} must be >= 1 "
                    "(or None: one draw per sample)."
                )
        if len(set(self.adapted_instructions)) != len(self.adapted_instructions):
            raise ConfigError("adapted_instructions contains duplicates.")

    def validate_features(self) -> None:
        if self.camera_keys is not None and self.input_features:
            cameras = {k for k, f in self.input_features.items() if f.type is FeatureType.VISUAL}
            unknown = sorted(set(self.camera_keys) - cameras)
            if unknown:
                raise ConfigError(
                    f"camera_keys={self.camera_keys}: {unknown} are not cameras of the input features "
                    f"(cameras: {sorted(cameras)})."
                )
            self.input_features = {
                k: f
                for k, f in self.input_features.items()
                if f.type is not FeatureType.VISUAL or k in self.camera_keys
            }
        if self.action_feature is None:
            raise ConfigError("detach needs an 'action' output feature; the dataset/env provides none.")
        has_state = self.robot_state_feature is not None or self.env_state_feature is not None
        if not self.image_features and not has_state:
            raise ConfigError(
                "detach needs at least one observation input: a camera ('observation.image' or "
                "'observation.images.<camera>'), 'observation.state' or 'observation.environment_state'; "
                f"got input_features={sorted(self.input_features or {})}."
            )
        for key, feature in self.image_features.items():
            if len(feature.shape) != 3 or feature.shape[0] != 3:
                raise ConfigError(f"Camera feature '{key}' has shape {feature.shape}; expected (3, H, W).")
        for key, feature in (self.input_features or {}).items():
            if feature.type in (FeatureType.STATE, FeatureType.ENV) and len(feature.shape) != 1:
                raise ConfigError(f"State feature '{key}' has shape {feature.shape}; expected a flat vector.")

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> list[int] | None:
        # One action per frame needs no temporal query: LeRobotDataset then reads each frame's own action,
        # about 5x faster per sample than a one-step delta query (the batch's action is then (B, action_dim)).
        return list(range(self.chunk_size)) if self.chunk_size > 1 else None

    @property
    def reward_delta_indices(self) -> None:
        return None
