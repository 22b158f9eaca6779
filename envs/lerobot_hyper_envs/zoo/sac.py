"""Zoo policies trained with stable-baselines3 SAC on the simulator's state (Meta-World's 39-d state,
Cheetah-Vel).

SAC's actor (`latent_pi` MLP + `mu` head) is exactly a zoo-architecture MLP: its deterministic action is
tanh(mu(latent_pi(state))), so saved checkpoints are the actor's Linear layers packed as rows [W | b].
"""

from collections.abc import Callable

import gymnasium as gym
import torch
from torch import nn

from lerobot_hyper.target_mlp import GeneratedWeights
from lerobot_policy_hyper.gen_hyprl.zoo.format import ZooArchitecture

CheckpointFn = Callable[[int, GeneratedWeights], None]


def require_stable_baselines3():
    try:
        import stable_baselines3
    except ImportError as err:
        raise ImportError(
            "--source=sac needs stable-baselines3: pip install 'lerobot_policy_hyper[rl]'."
        ) from err
    return stable_baselines3


def sac_actor_weights(model) -> GeneratedWeights:
    """The deterministic SAC actor as zoo rows: latent_pi's Linear layers, then mu; each (1, out, in + 1)."""
    linears = [layer for layer in model.actor.latent_pi if isinstance(layer, nn.Linear)] + [model.actor.mu]
    return [
        torch.cat([layer.weight, layer.bias[:, None]], dim=1).detach().clone().unsqueeze(0)
        for layer in linears
    ]


def sac_policy_kwargs(architecture: ZooArchitecture) -> dict:
    """SAC networks whose actor is `architecture` (critics keep SAC's 256 x 256)."""
    if (
        architecture.activation != "relu"
        or architecture.output_activation != "tanh"
        or architecture.image_key
    ):
        raise ValueError(
            "SAC zoo policies are state-only ReLU MLPs with a tanh output (SAC's squashed mean)."
        )
    return {"net_arch": {"pi": list(architecture.dims[1:-1]), "qf": [256, 256]}, "activation_fn": nn.ReLU}


def check_finite_weights(weights: GeneratedWeights, what: str) -> None:
    bad = [i for i, rows in enumerate(weights) if not torch.isfinite(rows).all()]
    if bad:
        raise FloatingPointError(
            f"{what}: layer(s) {bad} of the actor hold NaN or inf; lower --sac_learning_rate."
        )


def train_sac(
    env: gym.Env,
    architecture: ZooArchitecture,
    steps: int,
    checkpoint_steps: set[int],
    seed: int,
    on_checkpoint: CheckpointFn,
    sac_kwargs: dict,
    warm_start=None,
    what: str = "SAC",
) -> None:
    """Train SAC on `env` (a flat Box observation: the zoo policy's input) and call `on_checkpoint` at the
    given steps with the actor's weights; non-finite weights stop training with an error naming `what` and the
    step.

    `warm_start`: (teacher SAC, this env's target velocity) from `warm_start.train_teacher`; the run then
    starts from the teacher specialised to that velocity, with its relabelled replay buffer, and learns from
    step one.
    """
    sb3 = require_stable_baselines3()
    from stable_baselines3.common.callbacks import BaseCallback

    class SaveCheckpoints(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps in checkpoint_steps:
                weights = sac_actor_weights(self.model)
                check_finite_weights(weights, f"{what}, step {self.num_timesteps}")
                on_checkpoint(self.num_timesteps, weights)
            return True

    if warm_start is not None:
        sac_kwargs = {**sac_kwargs, "learning_starts": 0}  # the buffer is filled from the teacher's
    model = sb3.SAC(
        "MlpPolicy",
        env,
        seed=seed,
        device="cpu",
        verbose=0,
        policy_kwargs=sac_policy_kwargs(architecture),
        **sac_kwargs,
    )
    if warm_start is not None:
        from .warm_start import specialise

        specialise(*warm_start, student=model)
    model.learn(total_timesteps=steps, callback=SaveCheckpoints())
