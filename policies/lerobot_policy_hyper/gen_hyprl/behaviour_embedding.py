"""Stage 1b: behaviour embeddings (paper Eq. 2), as in Make-An-Agent's `behavior_embedding/embed_model.py`.

h = phi(tau_n) embeds the first n steps (states and actions) of a trajectory, v = psi(tau_hat) the M states at
its end: the post-success states, where the episode ran on past success (`lerobot-hyper-zoo` rollouts, demos
recorded with `--post_success_steps`), else the states reaching its end. A learned bilinear similarity W
scores every (h_i, v_j) pair of a batch; cross-entropy on the diagonal is Eq. 2. The generator is conditioned
on the behaviour embedding tau_e = (h, v), as the paper defines it, or on h alone, as the authors' code
(`traj` embeddings).
"""

import torch
import torch.nn.functional as F
from torch import Tensor, nn


class BehaviourEmbedding(nn.Module):
    def __init__(
        self, trajectory_dim: int, final_dim: int, embedding_dim: int, hidden_dim: int, final_hidden_dim: int
    ):
        super().__init__()
        self.trajectory_net = nn.Sequential(
            nn.Linear(trajectory_dim, hidden_dim),
            nn.ReLU(),
            nn.Linear(hidden_dim, hidden_dim),
            nn.ReLU(),
            nn.Linear(hidden_dim, embedding_dim),
        )
        self.final_states_net = nn.Sequential(
            nn.Linear(final_dim, final_hidden_dim),
            nn.LayerNorm(final_hidden_dim),
            nn.Tanh(),
            nn.Linear(final_hidden_dim, embedding_dim),
        )
        self.similarity = nn.Parameter(torch.rand(embedding_dim, embedding_dim))
        # Standardisation of the inputs (fitted on the training episodes, kept for prompt demos at
        # evaluation).
        self.register_buffer("trajectory_mean", torch.zeros(trajectory_dim))
        self.register_buffer("trajectory_std", torch.ones(trajectory_dim))
        self.register_buffer("final_mean", torch.zeros(final_dim))
        self.register_buffer("final_std", torch.ones(final_dim))

    def fit_standardisation(self, trajectories: Tensor, final_states: Tensor) -> None:
        with torch.no_grad():
            self.trajectory_mean.copy_(trajectories.mean(0))
            self.trajectory_std.copy_(trajectories.std(0, unbiased=False).clamp_min(1e-3))
            self.final_mean.copy_(final_states.mean(0))
            self.final_std.copy_(final_states.std(0, unbiased=False).clamp_min(1e-3))

    def embed_trajectory(self, trajectories: Tensor) -> Tensor:
        """h = phi(tau_n)."""
        return self.trajectory_net((trajectories - self.trajectory_mean) / self.trajectory_std)

    def embed_final_states(self, final_states: Tensor) -> Tensor:
        """v = psi(tau_hat)."""
        return self.final_states_net((final_states - self.final_mean) / self.final_std)

    def condition(self, trajectories: Tensor, final_states: Tensor, with_final_states: bool) -> Tensor:
        """The generator's condition: tau_e = [h ; v], or h alone."""
        h = self.embed_trajectory(trajectories)
        return torch.cat([h, self.embed_final_states(final_states)], dim=1) if with_final_states else h

    def contrastive_loss(self, trajectories: Tensor, final_states: Tensor) -> tuple[Tensor, Tensor]:
        """Eq. 2 over a batch of distinct episodes; returns (loss, top-1 accuracy of the pairing)."""
        h = self.embed_trajectory(trajectories)
        v = self.embed_final_states(final_states)
        logits = h @ self.similarity @ v.T
        logits = logits - logits.max(dim=1, keepdim=True).values  # as Make-An-Agent (CURL), for stability
        labels = torch.arange(len(h), device=h.device)
        return F.cross_entropy(logits, labels), (logits.argmax(1) == labels).float().mean()
