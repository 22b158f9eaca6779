"""`lerobot-hyper-zoo`: build the policy zoo Gen-HypRL learns from.

For each task, small policies of one fixed architecture are trained and saved along training (from
`--save_from_step`, every `--save_every` steps; the paper saves SAC checkpoints every 500 steps after 150k).
Each saved policy is measured in the simulator (`--eval_episodes`, episodes ending at success as in
`lerobot-eval`) and its own rollouts are recorded (`--rollout_episodes`, each running `--post_success_steps`
steps past success) into the zoo's rollouts dataset, `<output_dir>/rollouts`: the `--dataset` of
`lerobot-train --policy.type=gen_hyprl`, which pairs every policy with the behaviour embedding of its own
rollouts (as the paper and Make-An-Agent do).

Sources:
* `--source=sac`: stable-baselines3 SAC per task on the simulator's state, the paper's zoo.
  Meta-World: `--env.type=mw_multitask --env.obs_type=agent_pos --env.full_state=true` (the 39-d state,
  nothing rendered), Meta-World's dense reward, episodes running on past success to the 500-step limit.
  Cheetah-Vel: `--env.type=cheetah_vel --env.task=train`. `--sac_warm_start_steps=N` first trains one SAC over
  all the tasks' velocities and starts each task's SAC from it (`warm_start.py`), for machines where 550k
  steps per velocity from scratch are out of reach; it relabels Cheetah-Vel's reward for other velocities,
  which Meta-World's tasks (other rewards, other objects) do not allow.
* `--source=bc`: behaviour cloning on a LeRobotDataset of demos (`lerobot-hyper-record`);
  `--env.type=mw_multitask` measures and records each policy (LeRobot's `--env.type=metaworld` measures only:
  its episodes end at success).

An interrupted build continues with the same command plus `--resume=true` (`writer.py` says what is kept).

Examples:
    lerobot-hyper-zoo --source=sac --env.type=mw_multitask --env.task=reach-v3,door-open-v3 \
        --env.obs_type=agent_pos --env.full_state=true --output_dir=zoo/mw --steps=300000 \
        --save_from_step=150000 --save_every=5000
    lerobot-hyper-zoo --source=sac --env.type=cheetah_vel --env.task=train --output_dir=zoo/cheetah_vel \
        --sac_warm_start_steps=80000 --steps=2000 --save_from_step=250 --save_every=250
    lerobot-hyper-zoo --source=bc --dataset.repo_id=local/mw --dataset.root=data/mw --env.type=mw_multitask \
        --output_dir=zoo/mw_bc --steps=4000 --save_from_step=2000 --save_every=250 --seeds_per_task=2
"""

import dataclasses
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.configs import parser
from lerobot.configs.default import DatasetConfig
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGE, OBS_STATE
from lerobot.utils.utils import init_logging

from lerobot_hyper.deprecated_flags import accept_deprecated_flags
from lerobot_hyper.errors import ConfigError
from lerobot_hyper_envs.cheetah_vel import CheetahVelEnvConfig
from lerobot_hyper_envs.cheetah_vel.tasks import TASK_PARAMETER_PATTERN
from lerobot_hyper_envs.metaworld.configuration import MetaworldMultitaskEnvConfig
from lerobot_policy_hyper.gen_hyprl.zoo.featurizer import ZooFeaturizer
from lerobot_policy_hyper.gen_hyprl.zoo.format import ZooArchitecture

from .behaviour_cloning import FeaturisedDemos, checkpoint_schedule, train_task
from .rollouts import ROLLOUT_SEED_OFFSET, Measurement, RolloutRecorder, ZooEvaluator
from .sac import require_stable_baselines3, sac_policy_kwargs, train_sac
from .tasks import (
    SIMULATED_ENV_TYPES,
    ZooInputObservation,
    env_task_for,
    make_task_env,
    task_name_for,
    zoo_input_keys,
    zoo_tasks,
)
from .writer import PARTIAL_SUFFIX, ZooWriter, push_zoo_to_hub

SOURCES = ("bc", "sac")
# (steps, save_from_step, save_every) per source. SAC: the paper's 150k + 800 checkpoints x 500 steps.
DEFAULT_SCHEDULES = {"bc": (5_000, 2_500, 250), "sac": (550_000, 150_000, 500)}
WARM_START_NAME = "warm_start"
# Settings that do not change what the build writes; a resumed build may differ in them.
NOT_BUILD_SETTINGS = ("resume", "push_to_hub", "repo_id", "output_dir")
# The previous release's flags, accepted until the next one (and read in the build.json of its builds).
DEPRECATED_FLAGS = {"--lr": "--optimizer.lr"}


@dataclass
class BehaviourCloningOptimizerConfig:
    """bc: Adam over each task's policies (torch's defaults otherwise)."""

    lr: float = 1e-3


@dataclass
class ZooBuildConfig:
    source: str
    output_dir: Path
    # bc: the demos. sac: unused.
    dataset: DatasetConfig | None = None
    # sac: the tasks to train (mw_multitask or cheetah_vel). bc: where policies are measured and recorded
    # (optional).
    env: EnvConfig | None = None
    # Architecture shared by every policy of the zoo: an MLP with num_hidden_layers x hidden_dim ReLU layers.
    hidden_dim: int = 128
    num_hidden_layers: int = 2
    # Observations the policies read, concatenated. Default: bc [observation.state]; sac the env's
    # observation.environment_state if it gives one (Meta-World's 39-d state), else observation.state.
    state_keys: list[str] | None = None
    # bc: the camera, resized to image_size x image_size (0: state only).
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
    optimizer: BehaviourCloningOptimizerConfig = field(default_factory=BehaviourCloningOptimizerConfig)
    # sac (stable-baselines3 defaults otherwise)
    sac_learning_starts: int = 10_000
    sac_batch_size: int = 256
    sac_learning_rate: float = 3e-4
    # sac, Cheetah-Vel: steps of one SAC that reads the target velocity, trained on all the tasks' velocities
    # with relabelled replay, from which every task's SAC run starts (0: each task from scratch, as the
    # paper). Saved in <output_dir>/warm_start and reused by a resumed build. See warm_start.py for why.
    sac_warm_start_steps: int = 0
    # Episodes each saved policy is measured for (0: not measured).
    eval_episodes: int = 1
    # Episodes of each saved policy recorded into <output_dir>/rollouts (needs an env that runs past success:
    # mw_multitask or cheetah_vel; with no --env, bc zoos have no rollouts).
    rollout_episodes: int = 1
    # Steps recorded after the success step of each rollout: the post-success states of the behaviour
    # embedding (Make-An-Agent and the paper: 3). Rollouts that never succeed run to the step limit.
    post_success_steps: int = 3
    # Continue an interrupted build in --output_dir (same command otherwise): finished tasks are kept.
    resume: bool = False
    push_to_hub: bool = False
    repo_id: str | None = None  # Hub dataset repo of the zoo, e.g. <user>/metaworld_zoo

    def __post_init__(self):
        if self.source not in SOURCES:
            raise ConfigError(f"--source={self.source!r}: expected one of {SOURCES}.")
        defaults = DEFAULT_SCHEDULES[self.source]
        self.steps = self.steps or defaults[0]
        self.save_from_step = self.save_from_step or min(defaults[1], self.steps)
        self.save_every = self.save_every or defaults[2]
        self.output_dir = Path(self.output_dir)
        if self.source == "bc" and self.dataset is None:
            raise ConfigError("--source=bc needs the demos: --dataset.repo_id=... [--dataset.root=...].")
        if self.source == "sac":
            if not isinstance(self.env, CheetahVelEnvConfig | MetaworldMultitaskEnvConfig):
                raise ConfigError(
                    "--source=sac trains on a simulator's state: pass --env.type=mw_multitask "
                    "--env.obs_type=agent_pos --env.full_state=true, or --env.type=cheetah_vel."
                )
            if isinstance(self.env, MetaworldMultitaskEnvConfig) and self.env.obs_type != "agent_pos":
                raise ConfigError(
                    f"--env.obs_type={self.env.obs_type!r}: SAC zoo policies read the state only, so "
                    "nothing needs rendering; pass --env.obs_type=agent_pos --env.full_state=true."
                )
        if self.sac_warm_start_steps < 0:
            raise ConfigError(
                f"--sac_warm_start_steps={self.sac_warm_start_steps}: expected >= 0 (0: no warm start)."
            )
        if self.sac_warm_start_steps and not isinstance(self.env, CheetahVelEnvConfig):
            raise ConfigError(
                "--sac_warm_start_steps is for --source=sac --env.type=cheetah_vel: the warm start "
                "relabels Cheetah-Vel's reward for other velocities; Meta-World tasks train from scratch."
            )
        if self.seeds_per_task < 1 or self.hidden_dim < 1 or self.num_hidden_layers < 1:
            raise ConfigError("--seeds_per_task, --hidden_dim and --num_hidden_layers must be positive.")
        if self.eval_episodes < 0 or self.rollout_episodes < 0 or self.post_success_steps < 0:
            raise ConfigError("--eval_episodes, --rollout_episodes and --post_success_steps must be >= 0.")
        if self.records_rollouts and self.env.type not in SIMULATED_ENV_TYPES:
            raise ConfigError(
                f"--rollout_episodes={self.rollout_episodes} records each policy past its success, which "
                f"--env.type={self.env.type} does not run (its episodes end at success); use "
                f"--env.type={' or '.join(SIMULATED_ENV_TYPES)}, or --rollout_episodes=0."
            )
        if self.push_to_hub and not self.repo_id:
            raise ConfigError("--push_to_hub=true needs --repo_id=<user>/<zoo>.")
        checkpoint_schedule(self.steps, self.save_from_step, self.save_every)

    @property
    def records_rollouts(self) -> bool:
        return self.env is not None and self.rollout_episodes > 0

    @property
    def seeds(self) -> list[int]:
        return [self.seed + k for k in range(self.seeds_per_task)]

    @property
    def checkpoint_steps(self) -> set[int]:
        return checkpoint_schedule(self.steps, self.save_from_step, self.save_every)

    def build_settings(self) -> dict:
        """What the build writes depends on, as JSON: `build.json`, compared by `--resume=true`."""
        settings = {k: v for k, v in dataclasses.asdict(self).items() if k not in NOT_BUILD_SETTINGS}
        return json.loads(json.dumps(settings, default=str))


def feature_dim(features: dict, key: str) -> int:
    if key not in features:
        raise KeyError(
            f"--state_keys names {key!r}, which the data does not have; it has {sorted(features)}."
        )
    return math.prod(features[key]["shape"])


def _writer(
    cfg: ZooBuildConfig,
    architecture: ZooArchitecture,
    featurizer: ZooFeaturizer,
    tasks: list[str],
    recorder: RolloutRecorder | None,
    **kwargs,
) -> ZooWriter:
    return ZooWriter(
        cfg.output_dir,
        architecture,
        featurizer.input_mean,
        featurizer.input_std,
        tasks,
        cfg.build_settings(),
        cfg.resume,
        rollout_features=recorder.features if recorder else None,
        fps=cfg.env.fps if recorder else None,
        post_success_steps=cfg.post_success_steps if recorder else 0,
        deprecated_flags=DEPRECATED_FLAGS,
        **kwargs,
    )


def _close(*simulators: ZooEvaluator | RolloutRecorder | None) -> None:
    for simulator in simulators:
        if simulator is not None:
            simulator.close()


def _rollouts(
    cfg: ZooBuildConfig,
    recorder: RolloutRecorder | None,
    writer: ZooWriter,
    part: LeRobotDataset | None,
    task: str,
    instruction: str,
    weights,
) -> list[int]:
    if recorder is None:
        return []
    first_seed = cfg.seed + ROLLOUT_SEED_OFFSET + writer.committed_rollouts + part.meta.total_episodes
    return recorder.record(part, task, instruction, weights, first_seed, cfg.rollout_episodes)


def build_bc(cfg: ZooBuildConfig) -> ZooWriter:
    dataset = LeRobotDataset(cfg.dataset.repo_id, root=cfg.dataset.root, episodes=cfg.dataset.episodes)
    features = dataset.meta.features
    image_key = cfg.image_key if cfg.image_size > 0 else None
    if image_key is not None and image_key not in features:
        raise KeyError(
            f"--image_key={image_key!r} is not in the dataset ({sorted(features)}); or --image_size=0."
        )
    state_keys = cfg.state_keys or [OBS_STATE]
    in_dim = (3 * cfg.image_size**2 if image_key else 0) + sum(feature_dim(features, k) for k in state_keys)
    architecture = ZooArchitecture(
        dims=(in_dim, *[cfg.hidden_dim] * cfg.num_hidden_layers, feature_dim(features, ACTION)),
        state_keys=tuple(state_keys),
        image_key=image_key,
        image_size=cfg.image_size if image_key else 0,
    )
    demos = FeaturisedDemos(dataset, ZooFeaturizer(architecture))
    featurizer = ZooFeaturizer(architecture, *demos.standardisation())
    recorder = RolloutRecorder(cfg.env, featurizer, cfg.post_success_steps) if cfg.records_rollouts else None
    tasks = [task_name_for(instruction) for instruction in demos.instructions]
    writer = _writer(cfg, architecture, featurizer, tasks, recorder)
    measure = cfg.env is not None and cfg.eval_episodes > 0
    evaluator = ZooEvaluator(cfg.env, featurizer, cfg.eval_episodes, cfg.seed) if measure else None
    unmeasured = [Measurement(None, None)] * len(cfg.seeds)
    try:
        for instruction, task in zip(demos.instructions, tasks, strict=True):
            if writer.is_completed(task):
                continue
            logging.info(f"Behaviour cloning {len(cfg.seeds)} policies of {instruction!r}")
            part = writer.start_task(task)
            env_task = env_task_for(cfg.env, instruction) if recorder else None
            for step, weights in train_task(
                demos,
                featurizer,
                instruction,
                cfg.seeds,
                cfg.steps,
                cfg.batch_size,
                cfg.optimizer.lr,
                cfg.checkpoint_steps,
            ):
                measured = evaluator.measure(instruction, weights) if evaluator else unmeasured
                for k, (seed, measurement) in enumerate(zip(cfg.seeds, measured, strict=True)):
                    own = [w[k : k + 1] for w in weights]
                    episodes = _rollouts(cfg, recorder, writer, part, env_task, instruction, own)
                    writer.add(
                        own,
                        episodes,
                        task=task,
                        instruction=instruction,
                        source="bc",
                        seed=seed,
                        step=step,
                        success=measurement.success,
                        mean_return=measurement.mean_return,
                    )
            writer.complete_task()
        writer.finish()
    finally:
        _close(evaluator, recorder)
    return writer


def sac_architecture(cfg: ZooBuildConfig, env_cfg: EnvConfig) -> ZooArchitecture:
    features = {env_cfg.features_map[k]: {"shape": f.shape} for k, f in env_cfg.features.items()}
    state_keys = cfg.state_keys or [OBS_ENV_STATE if OBS_ENV_STATE in features else OBS_STATE]
    in_dim = sum(feature_dim(features, key) for key in state_keys)
    return ZooArchitecture(
        dims=(in_dim, *[cfg.hidden_dim] * cfg.num_hidden_layers, feature_dim(features, ACTION)),
        state_keys=tuple(state_keys),
    )


def build_sac(cfg: ZooBuildConfig) -> ZooWriter:
    require_stable_baselines3()
    env_cfg = (
        dataclasses.replace(cfg.env, render_mode=None)
        if isinstance(cfg.env, CheetahVelEnvConfig)
        else cfg.env
    )
    tasks = zoo_tasks(env_cfg)
    architecture = sac_architecture(cfg, env_cfg)
    raw_keys = zoo_input_keys(env_cfg, architecture)
    featurizer = ZooFeaturizer(architecture)  # SAC sees raw states: identity standardisation
    recorder = RolloutRecorder(env_cfg, featurizer, cfg.post_success_steps) if cfg.records_rollouts else None
    pattern = TASK_PARAMETER_PATTERN if isinstance(env_cfg, CheetahVelEnvConfig) else None
    writer = _writer(
        cfg,
        architecture,
        featurizer,
        [t.name for t in tasks],
        recorder,
        task_parameter_pattern=pattern,
        kept_folders=(WARM_START_NAME,),
    )
    evaluator = ZooEvaluator(env_cfg, featurizer, cfg.eval_episodes, cfg.seed) if cfg.eval_episodes else None
    sac_kwargs = {
        "learning_starts": cfg.sac_learning_starts,
        "batch_size": cfg.sac_batch_size,
        "learning_rate": cfg.sac_learning_rate,
    }
    teacher = None
    try:
        if cfg.sac_warm_start_steps and not writer.complete:
            from .warm_start import train_teacher

            teacher_env = make_task_env(env_cfg, tasks[0].name)
            teacher = train_teacher(
                teacher_env,
                [t.task_parameter for t in tasks],
                cfg.sac_warm_start_steps,
                cfg.seed,
                sac_policy_kwargs(architecture),
                sac_kwargs,
                writer.created_path(WARM_START_NAME),
                writer.created_path(WARM_START_NAME + PARTIAL_SUFFIX),
            )
            teacher_env.close()  # the runs below use the teacher's networks and replay only
        for task in tasks:
            if writer.is_completed(task.name):
                continue
            part = writer.start_task(task.name)
            for seed in cfg.seeds:
                what = f"SAC on task {task.name} ({task.instruction!r}), seed {seed}"
                logging.info(what)

                # called during train_sac, in this iteration (the defaults bind this iteration's values)
                def save(step: int, weights, seed=seed, task=task, part=part) -> None:
                    measured = (
                        evaluator.measure(task.instruction, weights)[0]
                        if evaluator
                        else Measurement(None, None)
                    )
                    episodes = _rollouts(cfg, recorder, writer, part, task.name, task.instruction, weights)
                    writer.add(
                        weights,
                        episodes,
                        task=task.name,
                        instruction=task.instruction,
                        source="sac",
                        seed=seed,
                        step=step,
                        task_parameter=task.task_parameter,
                        success=measured.success,
                        mean_return=measured.mean_return,
                    )

                env = ZooInputObservation(make_task_env(env_cfg, task.name), raw_keys)
                train_sac(
                    env,
                    architecture,
                    cfg.steps,
                    cfg.checkpoint_steps,
                    seed,
                    save,
                    sac_kwargs,
                    warm_start=(teacher, task.task_parameter) if teacher else None,
                    what=what,
                )
                env.close()
            writer.complete_task()
        writer.finish()
    finally:
        _close(evaluator, recorder)
    return writer


def _mean_or_dash(values: list[float]) -> str:
    return f"{sum(values) / len(values):12.3f}" if values else f"{'-':>12}"


def print_summary(writer: ZooWriter, cfg: ZooBuildConfig) -> None:
    manifest = writer.manifest
    entries = manifest.entries
    print(
        f"\nPolicy zoo: {len(entries)} policies of MLP dims {manifest.architecture.dims} in {cfg.output_dir}"
    )
    print(f"{'task':<28} {'policies':>8} {'rollouts':>8} {'mean success':>12} {'mean return':>12}")
    for task in manifest.completed_tasks:
        mine = [e for e in entries if e.task == task]
        success = [e.success for e in mine if e.success is not None]
        returns = [e.mean_return for e in mine if e.mean_return is not None]
        rollouts = sum(len(e.rollout_episodes) for e in mine)
        print(
            f"{task[:28]:<28} {len(mine):>8} {rollouts:>8} {_mean_or_dash(success)} {_mean_or_dash(returns)}"
        )
    if manifest.rollouts is not None:
        print(
            f"rollouts dataset (each policy's own rollouts): --dataset.repo_id={manifest.rollouts_repo_id} "
            f"--dataset.root={cfg.output_dir / manifest.rollouts}"
        )
    else:
        print("no rollouts recorded: train gen_hyprl on demos with --policy.pairing=task")


@parser.wrap()
def build_zoo(cfg: ZooBuildConfig) -> ZooWriter:
    writer = build_bc(cfg) if cfg.source == "bc" else build_sac(cfg)
    print_summary(writer, cfg)
    if cfg.push_to_hub:
        print(f"pushed: {push_zoo_to_hub(cfg.output_dir, cfg.repo_id)}")
    return writer


def main():
    init_logging()
    accept_deprecated_flags(DEPRECATED_FLAGS, "lerobot-hyper-zoo")
    build_zoo()


if __name__ == "__main__":
    main()
