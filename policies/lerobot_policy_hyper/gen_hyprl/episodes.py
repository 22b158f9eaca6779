"""Per-episode trajectory vectors of a LeRobotDataset, the inputs of the behaviour embedding (paper Eq. 2).

tau_n is the first n frames of [state, action] (short episodes repeat their last frame), tau_hat the states of
the last M frames. Images are never read: only the flat state / environment-state columns and the actions.
"""

from dataclasses import dataclass, field
from pathlib import Path

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_hyper.finite import check_finite

EPISODE_INDEX = "episode_index"


def episode_vectors(
    states: Tensor, actions: Tensor, trajectory_steps: int, final_steps: int
) -> tuple[Tensor, Tensor]:
    """(T, S) states and (T, A) actions of one episode -> (tau_n flat (n * (S + A)), tau_hat flat (M * S))."""
    first = torch.arange(trajectory_steps).clamp_max(len(states) - 1)
    last = (len(states) - final_steps + torch.arange(final_steps)).clamp_min(0)
    trajectory = torch.cat([states[first], actions[first]], dim=1).flatten()
    return trajectory, states[last].flatten()


@dataclass
class EpisodeTable:
    episode_index: Tensor  # (E,) the dataset's episode indices
    instructions: list[str]  # (E) each episode's task string
    trajectories: Tensor  # (E, n * (S + A))
    final_states: Tensor  # (E, M * S)
    # Requested keys of each episode's first frame, as LeRobot's loader gives them (images float CHW in [0,
    # 1]).
    first_frames: dict[str, Tensor] = field(default_factory=dict)

    def __post_init__(self):
        self._row_of = {int(e): row for row, e in enumerate(self.episode_index)}

    def rows(self, episode_index: Tensor) -> Tensor:
        """Rows of the table for a batch's `episode_index` values."""
        missing = sorted({int(e) for e in episode_index} - set(self._row_of))
        if missing:
            raise KeyError(
                f"Episodes {missing} of the batch are not in the dataset the policy read its episodes from."
            )
        return torch.tensor([self._row_of[int(e)] for e in episode_index], dtype=torch.long)

    def rows_of(self, instruction: str) -> Tensor:
        return torch.tensor(
            [i for i, text in enumerate(self.instructions) if text == instruction], dtype=torch.long
        )


def load_episode_table(
    repo_id: str,
    root: str | Path | None,
    state_keys: list[str],
    trajectory_steps: int,
    final_steps: int,
    first_frame_keys: tuple[str, ...] = (),
) -> EpisodeTable:
    dataset = LeRobotDataset(repo_id, root=root)
    missing = [key for key in [*state_keys, ACTION] if key not in dataset.meta.features]
    if missing:
        raise KeyError(
            f"Dataset {repo_id} lacks {missing}, needed for behaviour embeddings (it has "
            f"{sorted(dataset.meta.features)}); set --policy.embedding_state_keys."
        )
    columns = dataset.hf_dataset.select_columns([*state_keys, ACTION, EPISODE_INDEX]).with_format("torch")[:]
    for key in [*state_keys, ACTION]:
        check_finite(key, columns[key], f"values in dataset {repo_id}")
    states = torch.cat([columns[key].float().flatten(start_dim=1) for key in state_keys], dim=1)
    episode_of_frame = columns[EPISODE_INDEX]
    tasks_of_episode = dict(
        zip(dataset.meta.episodes[EPISODE_INDEX], dataset.meta.episodes["tasks"], strict=True)
    )
    indices, instructions, trajectories, finals, first_rows = [], [], [], [], []
    for episode in torch.unique(episode_of_frame).tolist():
        tasks = tasks_of_episode[episode]
        if len(tasks) != 1:
            raise ValueError(
                f"Episode {episode} of {repo_id} has tasks {tasks}; Gen-HypRL needs one task per episode."
            )
        frames = episode_of_frame == episode
        first_rows.append(int(torch.nonzero(frames)[0]))
        trajectory, final = episode_vectors(
            states[frames], columns[ACTION][frames].float(), trajectory_steps, final_steps
        )
        indices.append(episode)
        instructions.append(tasks[0])
        trajectories.append(trajectory)
        finals.append(final)
    first = dataset.hf_dataset.select_columns(list(first_frame_keys))[first_rows] if first_frame_keys else {}
    first_frames = {key: torch.stack(values) for key, values in first.items()}
    return EpisodeTable(
        torch.tensor(indices), instructions, torch.stack(trajectories), torch.stack(finals), first_frames
    )
