"""What a gen_hyprl training run learns from: the zoo's policies paired with the dataset's episodes.

lerobot-train's batches are frames of the `--dataset`; each frame stands for its episode. With
`pairing=own_rollout` (the paper's and Make-An-Agent's pairing) the dataset is the zoo's rollouts dataset and
an episode trains with the zoo policy that produced it (`ZooEntry.rollout_episodes`): a training sample is
(that policy's parameters or latent, the behaviour embedding of its own rollout). With `pairing=task` an
episode (e.g. an expert demo) trains with a zoo policy of its task drawn at random.
"""

from dataclasses import dataclass

import torch
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_hyper.finite import check_finite

from .configuration_gen_hyprl import GenHypRLConfig
from .episodes import EpisodeTable, load_episode_table
from .zoo.featurizer import ZooFeaturizer, act
from .zoo.format import PolicyZoo, ZooArchitectureError, unflatten_weights

# A rollout's recorded first action and its policy's action on the recorded first observation agree to float32
# rounding: the dataset is that policy's rollout.
OWN_ACTION_ATOL = 1e-4
CHECK_CHUNK = 1024  # episodes whose policies are run at once by that check


@dataclass
class TrainingData:
    zoo: PolicyZoo
    parameters: Tensor  # (N, num_parameters): every zoo policy, manifest order
    episodes: EpisodeTable
    pairing: str
    dataset_name: str = "the dataset"

    def __post_init__(self):
        self._entries_of: dict[str, list[int]] = {}
        for row, entry in enumerate(self.zoo.manifest.entries):
            self._entries_of.setdefault(entry.instruction, []).append(row)
        self._policy_of_episode = self._own_policies() if self.pairing == "own_rollout" else None

    def _own_policies(self) -> Tensor:
        """Row of the zoo policy that produced each episode of the table."""
        zoo, owner = self.zoo, self.zoo.entry_of_rollout_episodes()
        if not owner:
            raise ValueError(
                f"The zoo at {zoo.root} records no rollouts of its policies (built without a simulator, or "
                "with "
                "--rollout_episodes=0), and --policy.pairing=own_rollout pairs each policy with its own "
                "rollouts: "
                "rebuild the zoo with lerobot-hyper-zoo --env.type=..., or train on demos with "
                "--policy.pairing=task."
            )
        rows = []
        hint = (
            f"with --policy.pairing=own_rollout, train on the zoo's rollouts: --dataset.repo_id="
            f"{zoo.manifest.rollouts_repo_id} --dataset.root={zoo.rollouts_root}"
        )
        for episode, instruction in zip(
            self.episodes.episode_index.tolist(), self.episodes.instructions, strict=True
        ):
            if episode not in owner:
                raise ValueError(
                    f"Episode {episode} of {self.dataset_name} is not a rollout of any policy of the zoo "
                    f"at {zoo.root}; {hint}."
                )
            entry = zoo.manifest.entries[owner[episode]]
            if entry.instruction != instruction:
                raise ValueError(
                    f"Episode {episode} of {self.dataset_name} has task {instruction!r}, but the zoo lists "
                    "it as a "
                    f"rollout of {entry.file} (task {entry.instruction!r}): the dataset is not this zoo's "
                    "rollouts; "
                    f"{hint}."
                )
            rows.append(owner[episode])
        rows = torch.tensor(rows, dtype=torch.long)
        self._check_produced_by(rows, hint)
        return rows

    def _check_produced_by(self, policy_rows: Tensor, hint: str) -> None:
        """Each episode's first action is what its listed policy does on its first observation (zoo policies
        are deterministic): a dataset of other episodes with the same tasks and indices cannot pass for the
        rollouts.
        """
        zoo, frames = self.zoo, self.episodes.first_frames
        featurizer = ZooFeaturizer(zoo.architecture, zoo.input_mean, zoo.input_std)
        gaps = []
        for chunk in torch.arange(len(policy_rows)).split(CHECK_CHUNK):
            weights = unflatten_weights(self.parameters[policy_rows[chunk]], zoo.architecture.shape)
            with torch.no_grad():
                actions = act(
                    featurizer({k: v[chunk] for k, v in frames.items()}),
                    weights,
                    zoo.architecture,
                    torch.arange(len(chunk)),
                )
            gaps.append((actions - frames[ACTION][chunk]).abs().amax(dim=1))
        gaps = torch.cat(gaps)
        if (gaps > OWN_ACTION_ATOL).any():
            row = int(torch.argmax(gaps))
            entry = zoo.manifest.entries[int(policy_rows[row])]
            raise ValueError(
                f"Episode {int(self.episodes.episode_index[row])} of {self.dataset_name} was not produced by "
                f"{entry.file}, the zoo policy it is listed under (their first actions differ by "
                f"{gaps[row]:.3g}): "
                f"the dataset is not this zoo's rollouts; {hint}."
            )

    def policy_rows(self, episode_rows: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """The zoo policy (its row in `parameters`) each given episode of the table trains with."""
        if self._policy_of_episode is not None:
            return self._policy_of_episode[episode_rows]
        rows = []
        for row in episode_rows.tolist():
            candidates = self._entries_of[self.episodes.instructions[row]]
            rows.append(candidates[int(torch.randint(len(candidates), (1,), generator=generator))])
        return torch.tensor(rows, dtype=torch.long)

    def task_parameter(self, instruction: str) -> float:
        value = self.zoo.entries_for(instruction)[0].task_parameter
        if value is None:
            raise ValueError(
                f"The zoo's policies of {instruction!r} have no task_parameter; "
                "--policy.condition=task_parameter "
                "needs a parametric zoo (lerobot-hyper-zoo --source=sac) or use --policy.condition=behaviour."
            )
        return value


def load_training_data(config: GenHypRLConfig, dataset_meta) -> TrainingData:
    if config.zoo_path is None:
        raise ValueError(
            "Training gen_hyprl needs its policy zoo: --policy.zoo_path=<folder or Hub dataset repo id>."
        )
    if dataset_meta is None:
        raise ValueError(
            "Training gen_hyprl needs the dataset's episodes; train it with lerobot-train --dataset.*."
        )
    zoo = PolicyZoo(config.zoo_path, config.zoo_revision)
    zoo.check_complete()
    if zoo.architecture != config.zoo_architecture:
        raise ZooArchitectureError(
            f"The zoo at {zoo.root} holds policies of architecture {zoo.architecture}, but this policy was "
            "built "
            f"for {config.zoo_architecture}: continue a run with the zoo it started on."
        )
    # Own-rollout pairing checks each episode against its policy: it needs the first frame of what policies
    # read.
    first_frame_keys = (*zoo.architecture.observation_keys, ACTION) if config.pairing == "own_rollout" else ()
    episodes = load_episode_table(
        dataset_meta.repo_id,
        dataset_meta.root,
        config.embedding_state_keys,
        config.embedding_trajectory_steps,
        config.embedding_final_steps,
        first_frame_keys,
    )
    zoo.check_covers(list(dict.fromkeys(episodes.instructions)), what=f"Dataset {dataset_meta.repo_id}")
    parameters = zoo.flat_parameters()
    for entry, policy in zip(zoo.manifest.entries, parameters, strict=True):
        check_finite(entry.file, policy, f"weights in the zoo at {zoo.root}")
    return TrainingData(zoo, parameters, episodes, config.pairing, f"dataset {dataset_meta.repo_id}")
