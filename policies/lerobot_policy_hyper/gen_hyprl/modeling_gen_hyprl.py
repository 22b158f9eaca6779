"""Gen-HypRL policy: a policy zoo's parameter latents, generated from a task condition and decoded into an
MLP.

Training is staged by config: four `lerobot-train` runs, each starting from the previous run's checkpoint.

    1. --policy.type=gen_hyprl --policy.stage=autoencoder --policy.zoo_path=ZOO   parameter autoencoder
       (Eq. 1)
    2. --policy.path=<run 1>/checkpoints/last/pretrained_model --policy.stage=embedding
       (Eq. 2; behaviour only)
    3. --policy.path=<run 2 (or 1)>/... --policy.stage=hyplatent   generator + discriminator + Q (Eqs. 3-5)
    4. --policy.path=<run 3>/... --policy.stage=hypformer   (Eqs. 6-9)

One stage per run because every stage has its own optimiser (AdamW for Make-An-Agent's stages, Adam with betas
(0.5, 0.999) for the GAN and HypFormer) and trains with the earlier stages frozen; lerobot-train builds one
optimiser per run from the policy's preset, so each run reproduces one stage's recipe exactly, and every stage
leaves a checkpoint that can be inspected or evaluated (stage 3 already acts, without HypFormer).

Data: `--policy.zoo_path` is the policy zoo and `--dataset.*` its rollouts dataset (`<zoo>/rollouts`, written
by `lerobot-hyper-zoo`), where every episode is a rollout of one zoo policy. A batch's frames stand for their
episodes; each episode trains with the policy that produced it (`training_data.py`,
`--policy.pairing=own_rollout`), so `--batch_size` is the number of (zoo policy, its own trajectory) pairs per
step, as the authors' batch of 128. Images are never decoded by the policy itself; the condition is the
episode's behaviour embedding tau_e = (h, v) (`--policy.condition=behaviour`; h alone with
`--policy.behaviour_condition=trajectory`) or the zoo's task parameter (`task_parameter`, Cheetah-Vel's
velocity).

Acting: the instruction (`task`) maps to conditions: the behaviour embeddings of the task's prompt
demonstrations (`--policy.prompt_dataset_*`, one per sampled policy in turn), the stored mean condition of a
seen task, or the task parameter read from the instruction. From them `num_sampled_policies` latents are
generated (each refined by HypFormer from L = 8 generator samples, or taken from the generator alone with
`--policy.use_hypformer=false`), decoded once into MLP weights (cached per instruction) and run at every step;
evaluation episode e of a task runs policy e mod num_sampled_policies, so lerobot-eval's per-episode results
give per-policy success for top-k reporting.
"""

from collections import Counter

import torch
import torch.nn.functional as F
from lerobot.configs.types import FeatureType
from lerobot.policies.pretrained import PreTrainedPolicy
from torch import Tensor, nn
from torch.func import functional_call

from lerobot_hyper.checkpoints import StrictCheckpoints
from lerobot_hyper.finite import check_finite_loss
from lerobot_hyper.instruction_cache import GeneratedCache, unique_instructions
from lerobot_hyper.model_card import ModelCardHooks
from lerobot_hyper.policy_config import check_dataset_features, check_policy_config
from lerobot_hyper.target_mlp import GeneratedWeights

from .behaviour_embedding import BehaviourEmbedding
from .conditions import condition_from_instruction
from .configuration_gen_hyprl import GenHypRLConfig
from .episodes import EPISODE_INDEX, EpisodeTable, load_episode_table
from .hypformer import HypFormer, hypformer_losses
from .hyplatent import LatentDiscriminator, LatentGenerator, discriminator_loss, generator_adversarial_loss
from .normalizers import LimitsNormalizer
from .parameter_autoencoder import ParameterAutoencoder, autoencoder_loss
from .training_data import TrainingData, load_training_data
from .zoo.featurizer import ZooFeaturizer, act
from .zoo.format import PolicyZoo, ZooArchitectureError, unflatten_weights

TASK = "task"
ENCODE_CHUNK = 256  # zoo policies encoded per pass when latents of the whole zoo are needed


class GenHypRLPolicy(ModelCardHooks, StrictCheckpoints, PreTrainedPolicy):
    config_class = GenHypRLConfig
    name = "gen_hyprl"

    def __init__(self, config: GenHypRLConfig, dataset_stats=None, dataset_meta=None, **kwargs):
        check_policy_config(type(self), config)
        check_dataset_features(config, dataset_meta, self.name)
        super().__init__(config)
        config.validate_features()
        self.config = config
        self._dataset_meta = dataset_meta
        input_mean = input_std = None
        if config.zoo_architecture is None:  # a run from scratch: the zoo defines the decoded policies
            if config.zoo_path is None:
                raise ValueError(
                    "gen_hyprl learns from a policy zoo: pass --policy.zoo_path=<folder or repo id>."
                )
            zoo = PolicyZoo(config.zoo_path, config.zoo_revision)
            config.zoo_revision = (
                zoo.revision or config.zoo_revision
            )  # a Hub zoo is pinned to the commit read
            config.zoo_architecture = zoo.architecture
            config.task_parameter_pattern = (
                config.task_parameter_pattern or zoo.manifest.task_parameter_pattern
            )
            input_mean, input_std = zoo.input_mean, zoo.input_std
        architecture = config.zoo_architecture
        self._check_features()
        if config.embedding_state_keys is None:
            config.embedding_state_keys = [
                k for k, f in config.input_features.items() if f.type in (FeatureType.STATE, FeatureType.ENV)
            ]

        self.featurizer = ZooFeaturizer(architecture, input_mean, input_std)
        self.autoencoder = ParameterAutoencoder(
            architecture.shape,
            config.autoencoder_split_after_layers,
            config.autoencoder_latent_dim,
            config.autoencoder_depth,
            config.autoencoder_input_noise,
            config.autoencoder_latent_noise,
        )
        latent_dim = self.autoencoder.latent_shape[0] * self.autoencoder.latent_shape[1]
        condition_dim = config.condition_dim
        self.behaviour = self._build_behaviour_embedding() if config.condition == "behaviour" else None
        self.latent_normalizer = LimitsNormalizer(latent_dim)
        self.condition_normalizer = LimitsNormalizer(condition_dim)
        self.generator = LatentGenerator(
            config.noise_dim,
            condition_dim,
            latent_dim,
            config.generator_hidden_dims,
            config.generator_dropout,
        )
        self.discriminator = LatentDiscriminator(
            latent_dim, condition_dim, config.discriminator_hidden_dims, config.auxiliary_hidden_dims
        )
        self.hypformer = HypFormer(
            latent_dim,
            condition_dim,
            config.hypformer_dim,
            config.hypformer_num_heads,
            config.hypformer_feedforward_dim,
            config.hypformer_dropout,
            config.hypformer_attention_dropout,
        )
        # Conditions of the training tasks (raw, one row per config.seen_instructions), set by the hyplatent
        # stage.
        self.register_buffer("seen_conditions", torch.zeros(len(config.seen_instructions), condition_dim))

        self.requires_grad_(False)
        for module in self._stage_modules():
            module.requires_grad_(True)
        self._data: TrainingData | None = None
        self._zoo_latents: Tensor | None = None  # normalised latents of every zoo policy
        self._episode_conditions: Tensor | None = None  # normalised condition of every dataset episode
        self._prompt_episodes: EpisodeTable | None = None
        self._generated = GeneratedCache()
        self._num_forward = 0
        self._episodes_started: Counter[str] = Counter()
        self.reset()

    # ---- construction
    # ------------------------------------------------------------------------------------------
    def _check_features(self) -> None:
        architecture, features = self.config.zoo_architecture, self.config.input_features
        action_dim = self.config.action_feature.shape[0]
        if architecture.dims[-1] != action_dim:
            raise ZooArchitectureError(
                f"The zoo's policies output {architecture.dims[-1]} actions, the dataset/env has "
                f"{action_dim}."
            )
        missing = [key for key in architecture.observation_keys if key not in features]
        if missing:
            raise ValueError(
                f"The zoo's policies read {missing}, which are not inputs of this policy "
                f"({sorted(features)}); build the zoo from data with the same observations."
            )

    def _build_behaviour_embedding(self) -> BehaviourEmbedding:
        c = self.config
        unknown = [key for key in c.embedding_state_keys if key not in c.input_features]
        if unknown or not c.embedding_state_keys:
            raise ValueError(
                f"embedding_state_keys={c.embedding_state_keys}: expected flat inputs among "
                f"{sorted(c.input_features)}."
            )
        state_dim = sum(c.input_features[key].shape[0] for key in c.embedding_state_keys)
        action_dim = c.action_feature.shape[0]
        return BehaviourEmbedding(
            c.embedding_trajectory_steps * (state_dim + action_dim),
            c.embedding_final_steps * state_dim,
            c.embedding_dim,
            c.embedding_hidden_dim,
            c.embedding_final_hidden_dim,
        )

    def _stage_modules(self) -> list[nn.Module]:
        return {
            "autoencoder": [self.autoencoder],
            "embedding": [self.behaviour],
            "hyplatent": [self.generator, self.discriminator],
            "hypformer": [self.hypformer],
        }[self.config.stage]

    def train(self, mode: bool = True) -> "GenHypRLPolicy":
        # lerobot-train calls policy.train() every step; frozen stages stay in eval mode (BatchNorm, dropout).
        super().train(mode)
        trained = {id(module) for module in self._stage_modules()}
        for module in self.children():
            if id(module) not in trained:
                module.eval()
        return self

    def get_optim_params(self) -> list[nn.Parameter]:
        return [p for module in self._stage_modules() for p in module.parameters()]

    def reset(self) -> None:
        self._policy_slots: Tensor | None = None

    @property
    def _device(self) -> torch.device:
        return self.seen_conditions.device

    # ---- latents
    # -----------------------------------------------------------------------------------------------
    @torch.no_grad()
    def raw_policy_latents(self, parameters: Tensor) -> Tensor:
        """Flat zoo parameters (N, P) -> the autoencoder's latents, flattened (N, D)."""
        return torch.cat(
            [
                self.autoencoder.encode(chunk.to(self._device)).flatten(start_dim=1)
                for chunk in parameters.split(ENCODE_CHUNK)
            ]
        )

    def encode_policies(self, parameters: Tensor) -> Tensor:
        """Flat zoo parameters (N, P) -> normalised latents (N, D), the space HypLatent and HypFormer work
        in."""
        return self.latent_normalizer.normalize(self.raw_policy_latents(parameters))

    def decode_latents(self, latents: Tensor) -> GeneratedWeights:
        """Normalised latents (K, D) -> K policies' weights, rows (K, out, in + 1) per layer."""
        raw = self.latent_normalizer.denormalize(latents).view(len(latents), *self.autoencoder.latent_shape)
        return unflatten_weights(self.autoencoder.decode(raw), self.config.zoo_architecture.shape)

    def sample_generator(
        self, condition: Tensor, samples: int, generator: torch.Generator | None = None
    ) -> Tensor:
        """Normalised conditions (N, c) -> `samples` generator latents each, (N, samples, D)."""
        noise = torch.randn(len(condition) * samples, self.config.noise_dim, generator=generator).to(
            self._device
        )
        latents = self.generator(noise, condition.repeat_interleave(samples, dim=0))
        return latents.view(len(condition), samples, -1)

    @torch.no_grad()
    def sample_latents(self, instruction: str, count: int, use_hypformer: bool, seed: int) -> Tensor:
        """`count` normalised policy latents for an instruction: HypFormer-refined or the generator's own;
        latent k is conditioned on the instruction's condition k mod E (`conditions_for`)."""
        self._check_can_act(use_hypformer)
        conditions = self.condition_normalizer.normalize(self.conditions_for(instruction))
        condition = conditions[torch.arange(count) % len(conditions)]
        generator = torch.Generator().manual_seed(seed)
        samples = self.sample_generator(
            condition, self.config.num_latent_samples if use_hypformer else 1, generator
        )
        return self.hypformer.refine(samples, condition) if use_hypformer else samples[:, 0]

    # ---- conditions
    # --------------------------------------------------------------------------------------------
    def conditions_for(self, instruction: str) -> Tensor:
        """Raw (unnormalised) conditions (E, c) of a task: one per prompt demonstration of it
        (condition=behaviour, --policy.prompt_dataset_*), else the stored mean condition of a seen task, else
        the task parameter read from the instruction (condition=task_parameter)."""
        c = self.config
        if c.condition == "behaviour" and c.prompt_dataset_repo_id is not None:
            rows = self._prompt_table().rows_of(instruction)
            if len(rows):
                with torch.no_grad():
                    return self.behaviour_conditions(self._prompt_episodes, rows)
        if instruction in c.seen_instructions:
            return self.seen_conditions[c.seen_instructions.index(instruction)].unsqueeze(0)
        if c.condition == "task_parameter":
            return condition_from_instruction(instruction, c.task_parameter_pattern).to(self._device)
        if c.prompt_dataset_repo_id is None:
            raise KeyError(
                f"Instruction {instruction!r} is not one of the {len(c.seen_instructions)} training tasks "
                f"({c.seen_instructions}); for an unseen task give a prompt demonstration with "
                "--policy.prompt_dataset_repo_id=... [--policy.prompt_dataset_root=...]."
            )
        raise KeyError(f"The prompt dataset {c.prompt_dataset_repo_id} has no episode of {instruction!r}.")

    def _prompt_table(self) -> EpisodeTable:
        c = self.config
        if self._prompt_episodes is None:
            self._prompt_episodes = load_episode_table(
                c.prompt_dataset_repo_id,
                c.prompt_dataset_root,
                c.embedding_state_keys,
                c.embedding_trajectory_steps,
                c.embedding_final_steps,
            )
        return self._prompt_episodes

    # ---- acting
    # ------------------------------------------------------------------------------------------------
    def _check_can_act(self, use_hypformer: bool) -> None:
        if not self.config.seen_instructions:
            raise RuntimeError(
                f"This checkpoint (stage={self.config.stage}) has no trained generator yet: train "
                "--policy.stage=hyplatent before acting."
            )
        if use_hypformer and self.config.stage != "hypformer":
            raise RuntimeError(
                f"HypFormer is not trained in this checkpoint (stage={self.config.stage}): pass "
                "--policy.use_hypformer=false or train --policy.stage=hypformer."
            )

    @torch.no_grad()
    def policies_for(self, instruction: str) -> GeneratedWeights:
        """The `num_sampled_policies` decoded policies of an instruction (deterministic given
        sampling_seed)."""
        c = self.config
        return self.decode_latents(
            self.sample_latents(instruction, c.num_sampled_policies, c.use_hypformer, c.sampling_seed)
        )

    def _slots(self, instructions: list[str], inverse: Tensor) -> Tensor:
        """Which sampled policy each row runs: the row's episode number within its task, mod
        num_sampled_policies."""
        if self._policy_slots is None or len(self._policy_slots) != len(inverse):
            slots = []
            for row_instruction in inverse.tolist():
                text = instructions[row_instruction]
                slots.append(self._episodes_started[text] % self.config.num_sampled_policies)
                self._episodes_started[text] += 1
            self._policy_slots = torch.tensor(slots, dtype=torch.long)
        return self._policy_slots

    @torch.no_grad()
    def cached_policies(self, instructions: list[str]) -> GeneratedWeights:
        """Inference path: each instruction's decoded policies from the cache (decoded once), stacked in
        order."""
        per_instruction = [
            self._generated.get_or_create(self, text, lambda text=text: self.policies_for(text))
            for text in instructions
        ]
        return [torch.cat(layer) for layer in zip(*per_instruction, strict=True)]

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        self.eval()
        instructions, inverse = unique_instructions(batch.get(TASK))
        weights = self.cached_policies(instructions)
        group = inverse * self.config.num_sampled_policies + self._slots(instructions, inverse)
        features = self.featurizer(batch)
        return act(features, weights, self.config.zoo_architecture, group.to(features.device)).unsqueeze(1)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.predict_action_chunk(batch)[:, 0]

    # ---- training
    # ----------------------------------------------------------------------------------------------
    def _training_data(self) -> TrainingData:
        if self._data is None:
            self._data = load_training_data(self.config, self._dataset_meta)
            self._prepare_stage(self._data)
        return self._data

    @torch.no_grad()
    def _prepare_stage(self, data: TrainingData) -> None:
        """Per-run set-up of the stage from the (frozen) earlier stages: standardisation, latents,
        conditions."""
        episodes = data.episodes
        if self.config.stage == "embedding":
            self.behaviour.fit_standardisation(episodes.trajectories, episodes.final_states)
        if self.config.stage not in ("hyplatent", "hypformer"):
            return
        raw_conditions = self._raw_episode_conditions(data)
        if (
            self.config.stage == "hyplatent"
        ):  # the GAN's spaces are fixed here, and kept by the hypformer stage
            self.latent_normalizer.fit(self.raw_policy_latents(data.parameters))
            self.condition_normalizer.fit(raw_conditions)
            seen = list(dict.fromkeys(episodes.instructions))
            self.config.seen_instructions = seen
            self.seen_conditions = torch.stack(
                [raw_conditions[episodes.rows_of(text)].mean(0) for text in seen]
            ).to(self._device)
        self._zoo_latents = self.encode_policies(data.parameters)
        self._episode_conditions = self.condition_normalizer.normalize(raw_conditions)

    def behaviour_conditions(self, episodes: EpisodeTable, rows: Tensor | None = None) -> Tensor:
        """Raw behaviour conditions (E, c) of episodes: tau_e = (h, v), or h alone (`behaviour_condition`)."""
        rows = torch.arange(len(episodes.instructions)) if rows is None else rows
        return self.behaviour.condition(
            episodes.trajectories[rows].to(self._device),
            episodes.final_states[rows].to(self._device),
            self.config.uses_post_success_states,
        )

    def _raw_episode_conditions(self, data: TrainingData) -> Tensor:
        if self.config.condition == "behaviour":
            return self.behaviour_conditions(data.episodes)
        return torch.tensor(
            [[data.task_parameter(text)] for text in data.episodes.instructions], device=self._device
        )

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        if reduction != "mean":
            raise ValueError(
                "gen_hyprl's losses are batch-level (contrastive, adversarial): reduction must be 'mean'."
            )
        if EPISODE_INDEX not in batch:
            raise KeyError(
                f"The training batch has no '{EPISODE_INDEX}': train gen_hyprl on a LeRobotDataset."
            )
        unique_instructions(batch.get(TASK))  # validates the task strings
        data = self._training_data()
        rows = data.episodes.rows(batch[EPISODE_INDEX])
        loss, logs = getattr(self, f"_{self.config.stage}_loss")(data, rows)
        self._num_forward += 1
        return check_finite_loss(loss, f"{self.name} {self.config.stage}-stage"), logs

    def _autoencoder_loss(self, data: TrainingData, rows: Tensor) -> tuple[Tensor, dict]:
        parameters = data.parameters[data.policy_rows(rows)].to(self._device)
        reconstruction = self.autoencoder.reconstruct_for_training(parameters)
        loss = autoencoder_loss(reconstruction, parameters, self.config.autoencoder_loss_weight)
        return loss, {"reconstruction_mse": float(F.mse_loss(reconstruction.detach(), parameters))}

    def _embedding_loss(self, data: TrainingData, rows: Tensor) -> tuple[Tensor, dict]:
        episodes = torch.unique(rows)  # each episode once: it is the positive of its own row only
        loss, accuracy = self.behaviour.contrastive_loss(
            data.episodes.trajectories[episodes].to(self._device),
            data.episodes.final_states[episodes].to(self._device),
        )
        return loss, {"pairing_accuracy": accuracy.item(), "n_episodes": len(episodes)}

    def _hyplatent_loss(self, data: TrainingData, rows: Tensor) -> tuple[Tensor, dict]:
        c = self.config
        if len(rows) == 1:
            rows = rows.repeat(2)  # the generator's BatchNorm needs two samples
        condition = self._episode_conditions[rows]
        real = self._zoo_latents[data.policy_rows(rows).to(self._device)]  # the episodes' own policies
        fake = self.generator(torch.randn(len(rows), c.noise_dim, device=self._device), condition)
        # The generator's adversarial term must not train the discriminator: score fakes with frozen copies.
        frozen = {name: p.detach() for name, p in self.discriminator.named_parameters()}
        fake_logits, _ = functional_call(self.discriminator, frozen, (fake,))
        adversarial = generator_adversarial_loss(fake_logits, c.generator_label_noise)  # Eq. 3
        reconstruction = F.mse_loss(fake, real)  # the authors' extra term; logged either way
        _, reconstructed_condition = self.discriminator(fake)
        auxiliary = F.mse_loss(reconstructed_condition, condition)  # Eq. 5, trains G and F
        loss = adversarial + c.auxiliary_loss_weight * auxiliary
        if c.generator_reconstruction_weight:
            loss = loss + c.generator_reconstruction_weight * reconstruction
        logs = {
            "generator_adversarial": adversarial.item(),
            "generator_reconstruction": reconstruction.item(),
            "auxiliary": auxiliary.item(),
        }
        if self._num_forward % c.generator_steps_per_discriminator_step == 0:
            real_logits, _ = self.discriminator(real)
            fake_logits, _ = self.discriminator(fake.detach())
            critic = discriminator_loss(real_logits, fake_logits, c.real_label_noise)  # Eq. 4
            loss = loss + critic
            logs["discriminator"] = critic.item()
        return loss, logs

    def _hypformer_loss(self, data: TrainingData, rows: Tensor) -> tuple[Tensor, dict]:
        c = self.config
        condition = self._episode_conditions[rows]
        target = self._zoo_latents[data.policy_rows(rows).to(self._device)]
        with torch.no_grad():
            samples = self.sample_generator(condition, c.num_latent_samples)
        latent, residue = self.hypformer(samples, condition)
        terms = hypformer_losses(latent, residue, samples, target, c.residue_loss)
        loss = (
            c.similarity_loss_weight * terms["similarity"]
            + c.residue_loss_weight * terms["residue"]
            + c.consistency_loss_weight * terms["consistency"]
        )  # Eq. 9
        return loss, {name: value.item() for name, value in terms.items()}
