"""Behaviour cloning of zoo policies on LeRobotDataset demos, several seeds of one task trained side by side.

Frames are featurised once (images decoded once); each seed is one weight set of a grouped MLP
(`lerobot_hyper.target_mlp`), trained with Adam on the MSE between its squashed output and the demo actions.
"""

from collections.abc import Iterator

import torch
import torch.nn.functional as F
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION
from torch import Tensor, nn
from tqdm import tqdm

from lerobot_hyper.observation_encoder import check_finite
from lerobot_hyper.target_mlp import GeneratedWeights, kaiming_rows
from lerobot_policy_hyper.gen_hyprl.zoo.featurizer import ZooFeaturizer, act
from lerobot_policy_hyper.gen_hyprl.zoo.format import ZooArchitecture

# Pixels that never change across the demos would get a zero std; clamp so standardisation stays finite.
MIN_INPUT_STD = 1e-2


class FeaturisedDemos:
    """All frames of a LeRobotDataset as (raw features, actions, instruction index) tensors."""

    def __init__(self, dataset: LeRobotDataset, featurizer: ZooFeaturizer, batch_size: int = 256):
        features, actions, tasks = [], [], []
        loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=False)
        for batch in tqdm(loader, desc="featurising demos", unit="batch"):
            features.append(featurizer.raw_features(batch))  # checks the observations are finite
            check_finite(ACTION, batch[ACTION])
            actions.append(batch[ACTION])
            tasks += batch["task"]
        self.features = torch.cat(features)
        self.actions = torch.cat(actions)
        self.instructions = list(dict.fromkeys(tasks))
        self.task_of_frame = torch.tensor([self.instructions.index(t) for t in tasks])

    def standardisation(self) -> tuple[Tensor, Tensor]:
        return self.features.mean(0), self.features.std(0).clamp_min(MIN_INPUT_STD)

    def frames_of(self, instruction: str) -> Tensor:
        return torch.nonzero(self.task_of_frame == self.instructions.index(instruction)).squeeze(1)


def train_task(
    demos: FeaturisedDemos,
    featurizer: ZooFeaturizer,
    instruction: str,
    seeds: list[int],
    steps: int,
    batch_size: int,
    lr: float,
    checkpoint_steps: set[int],
) -> Iterator[tuple[int, GeneratedWeights]]:
    """Yields (step, weights of all seeds) at each checkpoint step; weight set k belongs to seeds[k]."""
    architecture: ZooArchitecture = featurizer.architecture
    generator = torch.Generator().manual_seed(seeds[0])
    per_seed = [kaiming_rows(architecture.shape, 1, torch.Generator().manual_seed(seed)) for seed in seeds]
    weights = nn.ParameterList(torch.cat(layer) for layer in zip(*per_seed, strict=True))
    optimizer = torch.optim.Adam(weights.parameters(), lr=lr)
    frames = demos.frames_of(instruction)
    group = torch.arange(len(seeds)).repeat_interleave(batch_size)
    for step in range(1, steps + 1):
        picked = frames[torch.randint(len(frames), (len(seeds) * batch_size,), generator=generator)]
        features = (demos.features[picked] - featurizer.input_mean) / featurizer.input_std
        loss = F.mse_loss(act(features, list(weights), architecture, group), demos.actions[picked])
        if not torch.isfinite(loss):
            raise FloatingPointError(
                f"Behaviour cloning of {instruction!r} (seeds {seeds}): the loss is {loss.item()} at step "
                f"{step}; "
                "the demos are finite, so lower --optimizer.lr."
            )
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        if step in checkpoint_steps:
            yield step, [w.detach().clone() for w in weights]


def checkpoint_schedule(steps: int, save_from_step: int, save_every: int) -> set[int]:
    """Steps at which policies are saved: save_from_step, then every save_every steps (the paper's SAC
    scheme)."""
    if not 1 <= save_from_step <= steps:
        raise ValueError(f"--save_from_step={save_from_step} must be in [1, --steps={steps}].")
    if save_every < 1:
        raise ValueError(f"--save_every={save_every} must be positive.")
    return set(range(save_from_step, steps + 1, save_every))
