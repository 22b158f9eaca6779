"""`lerobot-hyper-zoo`: build the policy zoo Gen-HypRL learns from.

For each task, small policies of one fixed architecture are trained and saved along training (from
`--save_from_step`, every `--save_every` steps; the paper saves SAC checkpoints every 500 steps after 150k), and
each saved policy is measured in the simulator. Two sources:

* `--source=bc`: behaviour cloning on a LeRobotDataset of demos (Meta-World demos from `lerobot-hyper-record`);
  `--env.type=metaworld` measures each policy's success rate.
* `--source=sac`: stable-baselines3 SAC for tasks without demos (`--env.type=cheetah_vel --env.task=train`);
  rollouts of each task's last policy are also recorded as a LeRobotDataset in `<output_dir>/rollouts`, the
  `--dataset` of `lerobot-train --policy.type=gen_hyprl`. `--sac_warm_start_steps=N` first trains one SAC over
  all the tasks' velocities and starts each task's SAC from it (`warm_start.py`), for machines where 550k steps
  per task from scratch are out of reach.

Examples:
    lerobot-hyper-zoo --source=bc --dataset.repo_id=local/mw --dataset.root=data/mw --env.type=metaworld \
        --output_dir=zoo/mw --steps=4000 --save_from_step=2000 --save_every=250 --seeds_per_task=2
    lerobot-hyper-zoo --source=sac --env.type=cheetah_vel --env.task=train --output_dir=zoo/cheetah_vel \
        --sac_warm_start_steps=80000 --steps=2000 --save_from_step=250 --save_every=250
"""

import dataclasses
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
from lerobot.configs import parser
from lerobot.configs.default import DatasetConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE
from lerobot.utils.utils import init_logging

from lerobot_hyper_envs.cheetah_vel import CheetahVelEnvConfig
from lerobot_hyper_envs.cheetah_vel.tasks import TASK_PARAMETER_PATTERN, VELOCITIES, instruction_for_velocity

from .behaviour_cloning import FeaturisedDemos, checkpoint_schedule, train_task
from .featurizer import ZooFeaturizer
from .format import ZooArchitecture, ZooWriter, push_zoo_to_hub
from .reinforcement import require_stable_baselines3, sac_policy_kwargs, train_sac
from .rollouts import Measurement, ZooEvaluator, record_rollouts, task_name_for

SOURCES = ("bc", "sac")
# (steps, save_from_step, save_every) per source. SAC: the paper's 150k + 800 checkpoints x 500 steps.
DEFAULT_SCHEDULES = {"bc": (5_000, 2_500, 250), "sac": (550_000, 150_000, 500)}


@dataclass
class ZooBuildConfig:
    source: str
    output_dir: Path
    # bc: the demos. sac: unused.
    dataset: DatasetConfig | None = None
    # bc: where policies are measured (optional). sac: the tasks to train (required, cheetah_vel).
    env: EnvConfig | None = None
    # Architecture shared by every policy of the zoo: an MLP with num_hidden_layers x hidden_dim ReLU layers.
    hidden_dim: int = 128
    num_hidden_layers: int = 2
    # bc: observations the policies read; the camera is resized to image_size x image_size (0: state only).
    state_keys: list[str] = field(default_factory=lambda: [OBS_STATE])
    image_key: str = OBS_IMAGE
    image_size: int = 8
    # Schedule per policy (defaults per source in DEFAULT_SCHEDULES).
    steps: int | None = None
    save_from_step: int | None = None
    save_every: int | None = None
    seeds_per_task: int = 1
    seed: int = 0
    # bc optimiser
    batch_size: int = 256
    lr: float = 1e-3
    # sac (stable-baselines3 defaults otherwise)
    sac_learning_starts: int = 10_000
    sac_batch_size: int = 256
    sac_learning_rate: float = 3e-4
    # sac: steps of one SAC that reads the target velocity, trained on all the tasks' velocities with relabelled
    # replay, from which every task's SAC run starts (0: each task from scratch, as the paper). Saved in
    # <output_dir>/warm_start and reused by a rerun. See zoo/warm_start.py for why.
    sac_warm_start_steps: int = 0
    # Episodes each saved policy is measured for (0: not measured).
    eval_episodes: int = 1
    # sac: episodes of each task's last policy recorded into <output_dir>/rollouts.
    rollout_episodes: int = 2
    push_to_hub: bool = False
    repo_id: str | None = None  # Hub dataset repo of the zoo, e.g. <user>/metaworld_zoo

    def __post_init__(self):
        if self.source not in SOURCES:
            raise ValueError(f"--source={self.source!r}: expected one of {SOURCES}.")
        defaults = DEFAULT_SCHEDULES[self.source]
        self.steps = self.steps or defaults[0]
        self.save_from_step = self.save_from_step or min(defaults[1], self.steps)
        self.save_every = self.save_every or defaults[2]
        self.output_dir = Path(self.output_dir)
        if self.source == "bc" and self.dataset is None:
            raise ValueError("--source=bc needs the demos: --dataset.repo_id=... [--dataset.root=...].")
        if self.source == "sac" and not isinstance(self.env, CheetahVelEnvConfig):
            raise ValueError("--source=sac trains Cheetah-Vel tasks: pass --env.type=cheetah_vel --env.task=train.")
        if self.sac_warm_start_steps < 0:
            raise ValueError(f"--sac_warm_start_steps={self.sac_warm_start_steps}: expected >= 0 (0: no warm start).")
        if self.sac_warm_start_steps and self.source != "sac":
            raise ValueError("--sac_warm_start_steps is for --source=sac only.")
        if self.seeds_per_task < 1 or self.hidden_dim < 1 or self.num_hidden_layers < 1:
            raise ValueError("--seeds_per_task, --hidden_dim and --num_hidden_layers must be positive.")
        if self.push_to_hub and not self.repo_id:
            raise ValueError("--push_to_hub=true needs --repo_id=<user>/<zoo>.")
        checkpoint_schedule(self.steps, self.save_from_step, self.save_every)

    @property
    def seeds(self) -> list[int]:
        return [self.seed + k for k in range(self.seeds_per_task)]

    @property
    def checkpoint_steps(self) -> set[int]:
        return checkpoint_schedule(self.steps, self.save_from_step, self.save_every)


def feature_dim(features: dict, key: str) -> int:
    if key not in features:
        raise KeyError(f"--state_keys names {key!r}, which the data does not have; it has {sorted(features)}.")
    return math.prod(features[key]["shape"])


def build_bc(cfg: ZooBuildConfig) -> ZooWriter:
    dataset = LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root, episodes=cfg.dataset.episodes)
    features = dataset.meta.features
    image_key = cfg.image_key if cfg.image_size > 0 else None
    if image_key is not None and image_key not in features:
        raise KeyError(f"--image_key={image_key!r} is not in the dataset ({sorted(features)}); or --image_size=0.")
    in_dim = (3 * cfg.image_size**2 if image_key else 0) + sum(feature_dim(features, k) for k in cfg.state_keys)
    architecture = ZooArchitecture(
        dims=(in_dim, *[cfg.hidden_dim] * cfg.num_hidden_layers, feature_dim(features, ACTION)),
        state_keys=tuple(cfg.state_keys), image_key=image_key, image_size=cfg.image_size if image_key else 0,
    )
    featurizer = ZooFeaturizer(architecture)
    demos = FeaturisedDemos(dataset, featurizer)
    mean, std = demos.standardisation()
    featurizer = ZooFeaturizer(architecture, mean, std)
    writer = ZooWriter(cfg.output_dir, architecture, mean, std)
    measure = cfg.env is not None and cfg.eval_episodes > 0
    evaluator = ZooEvaluator(cfg.env, featurizer, cfg.eval_episodes, cfg.seed) if measure else None
    unmeasured = [Measurement(None, None)] * len(cfg.seeds)
    try:
        for instruction in demos.instructions:
            logging.info(f"Behaviour cloning {len(cfg.seeds)} policies of {instruction!r}")
            for step, weights in train_task(demos, featurizer, instruction, cfg.seeds, cfg.steps, cfg.batch_size,
                                            cfg.lr, cfg.checkpoint_steps):
                measured = evaluator.measure(instruction, weights) if evaluator else unmeasured
                for k, (seed, measurement) in enumerate(zip(cfg.seeds, measured, strict=True)):
                    writer.add([w[k : k + 1] for w in weights], task=task_name_for(instruction),
                               instruction=instruction, source="bc", seed=seed, step=step,
                               success=measurement.success, mean_return=measurement.mean_return)
            writer.write_manifest()
    finally:
        if evaluator:
            evaluator.close()
    return writer


def build_sac(cfg: ZooBuildConfig) -> ZooWriter:
    env_cfg: CheetahVelEnvConfig = dataclasses.replace(cfg.env, render_mode=None)  # nothing here is watched
    state_key = next(k for k, v in env_cfg.features_map.items() if v == OBS_STATE)
    state_dim, action_dim = env_cfg.features[state_key].shape[0], env_cfg.features[ACTION].shape[0]
    architecture = ZooArchitecture(dims=(state_dim, *[cfg.hidden_dim] * cfg.num_hidden_layers, action_dim),
                                   state_keys=(OBS_STATE,))
    featurizer = ZooFeaturizer(architecture)  # SAC sees raw states: identity standardisation
    writer = ZooWriter(cfg.output_dir, architecture, featurizer.input_mean, featurizer.input_std,
                       task_parameter_pattern=TASK_PARAMETER_PATTERN)
    rollouts = LeRobotDataset.create(
        repo_id=f"local/{cfg.output_dir.name}_rollouts", fps=env_cfg.fps, root=cfg.output_dir / "rollouts",
        features={OBS_STATE: {"dtype": "float32", "shape": (state_dim,), "names": None},
                  ACTION: {"dtype": "float32", "shape": (action_dim,), "names": None}},
        use_videos=False,
    )
    evaluator = ZooEvaluator(env_cfg, featurizer, cfg.eval_episodes, cfg.seed)
    unmeasured = Measurement(None, None)
    sac_kwargs = {"learning_starts": cfg.sac_learning_starts, "batch_size": cfg.sac_batch_size,
                  "learning_rate": cfg.sac_learning_rate}
    teacher = None
    if cfg.sac_warm_start_steps:
        require_stable_baselines3()  # its install hint, before warm_start imports it
        from .warm_start import train_teacher

        teacher_env = gym.make(env_cfg.gym_id, **env_cfg.kwargs_for_task(env_cfg.task_indices[0]))
        teacher = train_teacher(teacher_env, [VELOCITIES[i] for i in env_cfg.task_indices], cfg.sac_warm_start_steps,
                                cfg.seed, sac_policy_kwargs(architecture), sac_kwargs, cfg.output_dir / "warm_start")
        teacher_env.close()  # the runs below use the teacher's networks and replay only
    try:
        for index in env_cfg.task_indices:
            velocity = VELOCITIES[index]
            instruction = instruction_for_velocity(velocity)
            for seed in cfg.seeds:
                logging.info(f"SAC on Cheetah-Vel task {index} (target velocity {velocity:.3f}), seed {seed}")
                saved = []

                def save(step: int, weights, seed=seed) -> None:  # called during train_sac, in this iteration
                    measured = evaluator.measure(instruction, weights)[0] if cfg.eval_episodes else unmeasured
                    writer.add(weights, task=str(index), instruction=instruction, source="sac", seed=seed, step=step,
                               task_parameter=velocity, mean_return=measured.mean_return)
                    saved.append(weights)

                env = gym.make(env_cfg.gym_id, **env_cfg.kwargs_for_task(index))
                train_sac(env, architecture, cfg.steps, cfg.checkpoint_steps, seed, save, sac_kwargs,
                          warm_start=(teacher, velocity) if teacher else None)
                env.close()
                if cfg.rollout_episodes:
                    record_rollouts(rollouts, env_cfg, featurizer, saved[-1], instruction, cfg.rollout_episodes,
                                    cfg.seed)
            writer.write_manifest()
    finally:
        evaluator.close()
        rollouts.finalize()
    return writer


def _mean_or_dash(values: list[float]) -> str:
    return f"{sum(values) / len(values):12.3f}" if values else f"{'-':>12}"


def print_summary(writer: ZooWriter, cfg: ZooBuildConfig) -> None:
    entries = writer.manifest.entries
    print(f"\nPolicy zoo: {len(entries)} policies of MLP dims {writer.manifest.architecture.dims} in {cfg.output_dir}")
    print(f"{'task':<28} {'policies':>8} {'mean success':>12} {'mean return':>12}")
    for task in dict.fromkeys(e.task for e in entries):
        mine = [e for e in entries if e.task == task]
        success = [e.success for e in mine if e.success is not None]
        returns = [e.mean_return for e in mine if e.mean_return is not None]
        print(f"{task[:28]:<28} {len(mine):>8} {_mean_or_dash(success)} {_mean_or_dash(returns)}")
    if cfg.source == "sac" and cfg.rollout_episodes:
        print(f"rollouts dataset: --dataset.repo_id=local/{cfg.output_dir.name}_rollouts "
              f"--dataset.root={cfg.output_dir / 'rollouts'}")


@parser.wrap()
def build_zoo(cfg: ZooBuildConfig) -> ZooWriter:
    writer = build_bc(cfg) if cfg.source == "bc" else build_sac(cfg)
    print_summary(writer, cfg)
    if cfg.push_to_hub:
        print(f"pushed: {push_zoo_to_hub(cfg.output_dir, cfg.repo_id)}")
    return writer


def main():
    init_logging()
    build_zoo()


if __name__ == "__main__":
    main()
