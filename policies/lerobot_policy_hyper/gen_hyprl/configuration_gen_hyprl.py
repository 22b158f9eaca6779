"""Configuration of Gen-HypRL (paper: "Gen-HypRL", Meta-World and Cheetah-Vel; authors' code
jayaramreddy10/gen-hyprl_code; its data pipeline is Make-An-Agent's, Liang et al. 2024).

Defaults are the paper's (the Meta-World setting), and the authors' values where the paper gives none:
Make-An-Agent's parameter autoencoder (one 1024-d token per parameter chunk, chunks split after the first
layer -> a 2 x 1024 latent, lambda = 1e3, Eq. 1) and behaviour embedding (h and v 128-d, hidden 1024,
contrastive, Eq. 2); every zoo policy paired with the behaviour embedding of its own rollouts, the condition
tau_e = (h, v); HypLatent exactly Eqs. 3-5 (a 128-d noise, the MLP U-Net generator 1024-512-256 with dropout
0.1, a 1024-1024-512 discriminator, Q a 2-layer MLP, lambda_reg = 1e3, Adam 2e-4 with betas (0.5, 0.999), 2
generator steps per discriminator step); HypFormer with L = 8 samples, 256-d tokens, 128 heads, lambda_sim =
lambda_res = lambda_c = 1e3 (Eqs. 6-9). For Cheetah-Vel the paper uses a 4-d noise and the target velocity as
the condition (`--policy.noise_dim=4 --policy.condition=task_parameter`).

Deviations, each a named switch (ablation rows of the recipes):
- `generator_reconstruction_weight=1000`: the authors' code adds 1e3 * MSE(generated latent, the paired
  policy's latent) to the generator's loss (Eq. 3 has no such term);
- `behaviour_condition=trajectory`: the condition is h alone, as the authors' code (`traj` embeddings);
- `pairing=task`: each training episode (e.g. an expert demo) is paired with a random zoo policy of its task,
  for zoos without rollouts (no simulator, e.g. LIBERO behaviour-cloning zoos);
- `residue_loss=smooth_l1`: the authors' code's Eq. 7.
"""

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import NormalizationMode
from lerobot.optim.optimizers import AdamConfig, AdamWConfig

from lerobot_hyper.errors import ConfigError

from .zoo.format import ZooArchitecture

STAGES = ("autoencoder", "embedding", "hyplatent", "hypformer")
CONDITIONS = ("behaviour", "task_parameter")
# tau_e = (h, v) (paper Eq. 2) or h = phi(tau_n) alone (authors' code).
BEHAVIOUR_CONDITIONS = ("trajectory_and_post_success", "trajectory")
# A training sample: a zoo policy and the behaviour of its own rollout (paper, Make-An-Agent), or an episode
# of the dataset and a random zoo policy of the episode's task.
PAIRINGS = ("own_rollout", "task")
RESIDUE_LOSSES = ("mse", "smooth_l1")


@PreTrainedConfig.register_subclass("gen_hyprl")
@dataclass
class GenHypRLConfig(PreTrainedConfig):
    # What this lerobot-train run trains; each later stage starts from the previous stage's checkpoint
    # (--policy.path=<previous run>/checkpoints/last/pretrained_model --policy.stage=<next>).
    stage: str = "autoencoder"
    # The policy zoo (a lerobot-hyper-zoo folder or a Hub dataset repo id). Training reads it; acting does
    # not.
    zoo_path: str | None = None
    zoo_revision: str | None = None
    # The zoo's fixed policy architecture; copied from the zoo when a run starts from scratch.
    zoo_architecture: ZooArchitecture | None = None
    # What conditions the generator: "behaviour" (behaviour embedding of the dataset's trajectories,
    # Meta-World) or "task_parameter" (the zoo's task parameter, e.g. Cheetah-Vel's target velocity).
    condition: str = "behaviour"
    # condition=behaviour: "trajectory_and_post_success" (tau_e = (h, v), paper Eq. 2) or "trajectory" (h
    # only).
    behaviour_condition: str = "trajectory_and_post_success"
    # "own_rollout": each dataset episode is a rollout of one zoo policy (the zoo's `rollouts` dataset) and
    # trains with that policy; "task": with a random zoo policy of the episode's task (datasets of demos).
    pairing: str = "own_rollout"
    # Regex with one group reading the task parameter from an unseen instruction; copied from the zoo if
    # unset.
    task_parameter_pattern: str | None = None

    # Decoded policies standardise their own inputs (statistics stored with the zoo), so LeRobot's normaliser
    # passes everything through.
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    # Stage 1a, parameter autoencoder (Make-An-Agent autoencoder/config.yaml)
    autoencoder_latent_dim: int = 1024
    autoencoder_split_after_layers: list[int] = field(default_factory=lambda: [0])
    autoencoder_depth: int = 1
    autoencoder_input_noise: float = 0.001
    autoencoder_latent_noise: float = 0.01
    autoencoder_loss_weight: float = 1e3  # lambda of Eq. 1
    autoencoder_lr: float = 1e-3
    autoencoder_weight_decay: float = 5e-3

    # Stage 1b, behaviour embedding (Make-An-Agent behavior_embedding/config_embed.yaml)
    # Flat observations the embedding reads; None: every state / environment-state input of the dataset.
    embedding_state_keys: list[str] | None = None
    embedding_trajectory_steps: int = 20  # n: first frames of tau_n
    # M: last frames of an episode, tau_hat: the post-success states of zoo rollouts (lerobot-hyper-zoo
    # records --post_success_steps after success) and of demos recorded with --post_success_steps
    # (Make-An-Agent: 3 x 39).
    embedding_final_steps: int = 3
    embedding_dim: int = 128
    embedding_hidden_dim: int = 1024
    embedding_final_hidden_dim: int = 256
    embedding_lr: float = 1e-4
    embedding_weight_decay: float = 1e-4

    # Stage 2, HypLatent (authors' train_cond_behaviour_unet1d.py / modelDropout.py)
    noise_dim: int = 128
    generator_hidden_dims: list[int] = field(default_factory=lambda: [1024, 512, 256])
    generator_dropout: float = 0.1
    discriminator_hidden_dims: list[int] = field(default_factory=lambda: [1024, 1024, 512])
    # Q: the paper's 2-layer MLP (its width is not given; the authors' code has one Linear: []).
    auxiliary_hidden_dims: list[int] = field(default_factory=lambda: [256])
    real_label_noise: tuple[float, float] = (0.01, 0.2)
    generator_label_noise: tuple[float, float] = (0.01, 0.3)
    # Weight of MSE(generated latent, the paired policy's latent) in the generator's loss: 0 is Eq. 3 as the
    # paper writes it; the authors' code uses 1e3.
    generator_reconstruction_weight: float = 0.0
    auxiliary_loss_weight: float = 1e3  # lambda_reg of Eq. 5
    generator_steps_per_discriminator_step: int = 2
    hyplatent_lr: float = 2e-4
    hyplatent_betas: tuple[float, float] = (0.5, 0.999)
    hyplatent_weight_decay: float = 1e-5

    # Stage 3, HypFormer (authors' train_unet1d_samplenet_residue.py / transformer_encoder_residue.py)
    num_latent_samples: int = 8  # L
    hypformer_dim: int = 256
    hypformer_num_heads: int = 128
    hypformer_feedforward_dim: int = 2048
    hypformer_dropout: float = 0.2
    hypformer_attention_dropout: float = 0.1
    similarity_loss_weight: float = 1e3
    residue_loss_weight: float = 1e3
    consistency_loss_weight: float = 1e3
    residue_loss: str = "mse"  # Eq. 7; the authors' code uses "smooth_l1"
    hypformer_lr: float = 2e-4
    hypformer_betas: tuple[float, float] = (0.5, 0.999)
    hypformer_weight_decay: float = 1e-5

    # Acting
    use_hypformer: bool = True  # False: decode the generator's samples directly (the paper's w/o HypFormer)
    # Policies sampled per instruction; evaluation episode e of a task runs policy e mod num_sampled_policies.
    num_sampled_policies: int = 1
    sampling_seed: int = 0
    # Demos of the evaluated tasks (condition=behaviour): sampled policy k of a task is conditioned on the
    # behaviour embedding of the task's episode k mod E (E episodes of it), as Make-An-Agent generates one
    # policy per trajectory. Required for unseen tasks; seen tasks without episodes here use their stored
    # condition (the mean over their training episodes).
    prompt_dataset_repo_id: str | None = None
    prompt_dataset_root: str | None = None

    # Filled by the hyplatent stage: the training tasks, whose conditions are stored in the checkpoint.
    seen_instructions: list[str] = field(default_factory=list)

    def __post_init__(self):
        super().__post_init__()
        choices = {
            "stage": (self.stage, STAGES),
            "condition": (self.condition, CONDITIONS),
            "behaviour_condition": (self.behaviour_condition, BEHAVIOUR_CONDITIONS),
            "pairing": (self.pairing, PAIRINGS),
            "residue_loss": (self.residue_loss, RESIDUE_LOSSES),
        }
        for name, (value, allowed) in choices.items():
            if value not in allowed:
                raise ConfigError(f"--policy.{name}={value!r}: expected one of {allowed}.")
        if self.stage == "embedding" and self.condition != "behaviour":
            raise ConfigError(
                "--policy.stage=embedding trains behaviour embeddings: it needs condition='behaviour'."
            )
        positive = {
            "num_sampled_policies": self.num_sampled_policies,
            "num_latent_samples": self.num_latent_samples,
            "noise_dim": self.noise_dim,
            "embedding_trajectory_steps": self.embedding_trajectory_steps,
            "embedding_final_steps": self.embedding_final_steps,
            "autoencoder_depth": self.autoencoder_depth,
            "generator_steps_per_discriminator_step": self.generator_steps_per_discriminator_step,
        }
        for name, value in positive.items():
            if value < 1:
                raise ConfigError(f"--policy.{name}={value} must be >= 1.")
        if self.hypformer_dim % self.hypformer_num_heads:
            raise ConfigError(
                f"hypformer_dim={self.hypformer_dim} must be divisible by "
                f"hypformer_num_heads={self.hypformer_num_heads}."
            )
        if not self.generator_hidden_dims or not self.discriminator_hidden_dims:
            raise ConfigError("generator_hidden_dims and discriminator_hidden_dims need at least one width.")
        if self.generator_reconstruction_weight < 0:
            raise ConfigError(
                f"--policy.generator_reconstruction_weight={self.generator_reconstruction_weight} must "
                "be >= 0 (0: Eq. 3 as the paper writes it; the authors' code: 1000)."
            )

    @property
    def uses_post_success_states(self) -> bool:
        return self.condition == "behaviour" and self.behaviour_condition == "trajectory_and_post_success"

    @property
    def condition_dim(self) -> int:
        if self.condition == "task_parameter":
            return 1
        return 2 * self.embedding_dim if self.uses_post_success_states else self.embedding_dim

    def get_optimizer_preset(self) -> AdamConfig | AdamWConfig:
        # No clipping: the authors train every stage unclipped (lerobot-train clips only for grad_clip_norm >
        # 0).
        if self.stage == "autoencoder":
            return AdamWConfig(
                lr=self.autoencoder_lr, weight_decay=self.autoencoder_weight_decay, grad_clip_norm=0
            )
        if self.stage == "embedding":
            return AdamWConfig(
                lr=self.embedding_lr, weight_decay=self.embedding_weight_decay, grad_clip_norm=0
            )
        if self.stage == "hyplatent":
            return AdamConfig(
                lr=self.hyplatent_lr,
                betas=self.hyplatent_betas,
                weight_decay=self.hyplatent_weight_decay,
                grad_clip_norm=0,
            )
        return AdamConfig(
            lr=self.hypformer_lr,
            betas=self.hypformer_betas,
            weight_decay=self.hypformer_weight_decay,
            grad_clip_norm=0,
        )

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        if self.action_feature is None:
            raise ConfigError("gen_hyprl needs an 'action' output feature; the dataset/env provides none.")

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None
