"""Record Meta-World scripted-expert demos as a LeRobotDataset v3.0 that matches Meta-World evaluation in
LeRobot.

Frames come from `MetaworldTaskEnv`, the env behind `--env.type=mw_multitask`: LeRobot's Meta-World camera
(corner2 with LeRobot's pose patch, flipped upright), action and observation keys, task strings and step
limit. The camera is rendered once, at `--render_size` (by default the size mw_multitask renders at,
`default_render_size`), and resized to `--image_size` with `lerobot_hyper.images.resize_uint8_hwc`, the
function the policies apply to evaluation frames;
`--render_size=480 --offsamples=4 --shadowsize=4096` renders LeRobot's own 480x480 frames instead (much
slower).
`--obs_type=agent_pos` records no camera and renders nothing: `observation.state` (and, with
`--full_state=true`,
`observation.environment_state`) only. Actions come from Meta-World's scripted expert (`metaworld.policies`),
clipped to [-1, 1] as executed. An episode ends at success, or `--post_success_steps` steps after it (the
expert acting on): the post-success states of Gen-HypRL's behaviour embedding, as `lerobot-hyper-zoo` records
its rollouts.

Seeds: episode k of task t resets with `seed + SEED_STRIDE * MT50.index(t) + k`, which draws its object and
goal positions, so no two tasks share a seed and a task's demos do not depend on which other tasks are
recorded in the same run. `--num_workers=N` records N episodes at a time in worker processes; the dataset is
the same.

The dataset is written to `<root>.partial` and moved to `--dataset.root` when complete; an interrupted run
(SIGINT, SIGTERM) keeps its finished episodes there and `--resume=true` continues it
(`lerobot_hyper_envs.dataset_writer`).

Example:
    lerobot-hyper-record --env.task=MT10 --episodes_per_task=50 --obs_type=agent_pos --full_state=true \
        --dataset.root=data/mt10_state
    lerobot-hyper-record --env.task=reach-v3,push-v3 --episodes_per_task=2 --image_size=64 \
        --dataset.root=/tmp/mw_demo
"""

import logging
from contextlib import closing
from dataclasses import dataclass, field

from datasets.utils.logging import disable_progress_bar
from lerobot.configs import parser
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGE, OBS_STATE
from lerobot.utils.utils import init_logging
from tqdm import tqdm

from lerobot_hyper.deprecated_flags import accept_deprecated_flags
from lerobot_hyper.errors import ConfigError
from lerobot_hyper.interrupts import exit_on_interrupt
from lerobot_hyper_envs.dataset_writer import (
    DEPRECATED_DATASET_FLAGS,
    DatasetSpec,
    DatasetWriter,
    GroupSummary,
    OutputDatasetConfig,
    SourceEpisode,
    flag_settings,
)
from lerobot_hyper_envs.metaworld.constants import (
    ACTION_DIM,
    AGENT_POS_DIM,
    DEFAULT_SHADOW_SIZE,
    EPISODE_LENGTH,
    FPS,
    OBS_TYPES,
    RAW_OBS_DIM,
    default_render_size,
)
from lerobot_hyper_envs.metaworld.expert_episodes import (
    ExpertEpisodeSettings,
    expert_episodes,
    single_threaded_torch,
)
from lerobot_hyper_envs.metaworld.splits import MT50, resolve_tasks

ROBOT_TYPE = "sawyer"
SEED_STRIDE = 10_000  # seeds reserved per task: caps --episodes_per_task
RECORDABLE_OBS_TYPES = tuple(
    t for t in OBS_TYPES if t.endswith("agent_pos")
)  # the expert's state is always stored


@dataclass
class MetaworldTasksConfig:
    # Comma list of Meta-World v3 task names (e.g. `reach-v3,push-v3`) and/or named splits: MT10, MT50,
    # ML10_train, ML10_test, ML45_train, ML45_test, or LeRobot's groups easy, medium, hard, very_hard.
    task: str


@dataclass
class MetaworldRecordConfig:
    env: MetaworldTasksConfig
    # The dataset written; its repo id defaults to `local/metaworld_<tasks>`. `--dataset.video=true` stores
    # `observation.image` as an MP4 video feature instead of PNG images inside the parquet files.
    dataset: OutputDatasetConfig = field(default_factory=OutputDatasetConfig)
    # Expert episodes run per task. Failed ones are dropped unless `keep_failed`, so a task may end up with
    # fewer.
    episodes_per_task: int = 10
    # Continue the interrupted run of these flags from `<root>.partial`, skipping its finished episodes.
    resume: bool = False
    # Base seed; see the module docstring for the per-episode scheme.
    seed: int = 0
    # "pixels_agent_pos": `observation.image` + 4-d `observation.state`; "agent_pos": no camera, nothing
    # rendered. The names of mw_multitask's --env.obs_type, which evaluates policies trained on either.
    obs_type: str = "pixels_agent_pos"
    # Side of the square `observation.image` (mw_multitask's --env.observation_size).
    image_size: int = 128
    # Side of the rendered frame, resized to `image_size`; default max(2 * image_size, 256), as mw_multitask.
    render_size: int | None = None
    # MuJoCo render quality, as mw_multitask's --env.offsamples / --env.shadowsize (LeRobot's env: 4 and
    # 4096).
    offsamples: int = 0
    shadowsize: int = DEFAULT_SHADOW_SIZE
    # Also store the raw 39-d Meta-World observation as `observation.environment_state`.
    full_state: bool = False
    # Keep episodes in which the expert did not succeed (they are counted as failed either way).
    keep_failed: bool = False
    # Stop an episode after this many steps (default: the env's own limit, 500).
    max_episode_steps: int | None = None
    # Steps recorded after the success step (within the step limit); 0: episodes end at success.
    post_success_steps: int = 0
    # Worker processes that run episodes in parallel (0: all in this process).
    num_workers: int = 0

    def __post_init__(self):
        if not 1 <= self.episodes_per_task <= SEED_STRIDE:
            raise ConfigError(
                f"--episodes_per_task must be in [1, {SEED_STRIDE}], got {self.episodes_per_task}."
            )
        if self.obs_type not in RECORDABLE_OBS_TYPES:
            raise ConfigError(
                f"--obs_type={self.obs_type!r}: expected one of {', '.join(RECORDABLE_OBS_TYPES)}."
            )
        if self.image_size < 1:
            raise ConfigError(f"--image_size must be positive, got {self.image_size}.")
        if self.render_size is None:
            self.render_size = default_render_size(self.image_size)
        if self.render_size < self.image_size:
            raise ConfigError(f"--render_size={self.render_size} must be >= --image_size={self.image_size}.")
        if self.max_episode_steps is not None and self.max_episode_steps < 1:
            raise ConfigError(f"--max_episode_steps must be positive, got {self.max_episode_steps}.")
        if self.num_workers < 0:
            raise ConfigError(f"--num_workers must be >= 0, got {self.num_workers}.")
        if self.post_success_steps < 0:
            raise ConfigError(f"--post_success_steps must be >= 0, got {self.post_success_steps}.")
        self.dataset.resolve("local/metaworld_" + self.env.task.replace(" ", "").replace(",", "_"))

    @property
    def with_camera(self) -> bool:
        return self.obs_type.startswith("pixels")

    @property
    def episode_settings(self) -> ExpertEpisodeSettings:
        """The episodes' settings as the workers get them; the env always observes the 39-d state, which the
        expert acts on."""
        env_kwargs = {
            "obs_type": self.obs_type,
            "full_state": True,
            "observation_size": self.image_size,
            "render_size": self.render_size,
            "offsamples": self.offsamples,
            "shadowsize": self.shadowsize,
            "episode_length": EPISODE_LENGTH,
            "success_ends_episode": self.post_success_steps == 0,
        }
        return ExpertEpisodeSettings(
            env_kwargs, self.full_state, self.max_episode_steps, self.post_success_steps
        )


def episode_seed(seed: int, task: str, episode_index: int) -> int:
    """The seed episode `episode_index` of `task` resets with (see the module docstring)."""
    return seed + SEED_STRIDE * MT50.index(task) + episode_index


def dataset_features(cfg: MetaworldRecordConfig) -> dict[str, dict]:
    features = {
        OBS_STATE: {"dtype": "float32", "shape": (AGENT_POS_DIM,), "names": None},
        ACTION: {"dtype": "float32", "shape": (ACTION_DIM,), "names": None},
    }
    if cfg.with_camera:
        features[OBS_IMAGE] = {
            "dtype": "video" if cfg.dataset.video else "image",
            "shape": (cfg.image_size, cfg.image_size, 3),
            "names": ["height", "width", "channels"],
        }
    if cfg.full_state:
        features[OBS_ENV_STATE] = {"dtype": "float32", "shape": (RAW_OBS_DIM,), "names": None}
    return features


@parser.wrap()
def record(cfg: MetaworldRecordConfig) -> list[GroupSummary]:
    tasks = resolve_tasks(cfg.env.task)
    spec = DatasetSpec(
        repo_id=cfg.dataset.repo_id,
        root=cfg.dataset.root,
        fps=FPS,
        features=dataset_features(cfg),
        robot_type=ROBOT_TYPE,
        use_videos=cfg.dataset.video and cfg.with_camera,
    )
    writer = DatasetWriter(
        "lerobot-hyper-record",
        spec,
        flag_settings(cfg),
        cfg.resume,
        cfg.keep_failed,
        title="Meta-World expert demos",
        nothing_recorded="The expert failed all {failed} episode(s) (check --max_episode_steps)",
    )
    episodes = [SourceEpisode(task, k) for task in tasks for k in range(cfg.episodes_per_task)]
    with writer:
        pending = writer.pending(episodes)
        logging.info(
            f"Recording {len(pending)} of {len(episodes)} expert episode(s) ({cfg.episodes_per_task} per "
            f"task, {len(tasks)} task(s))"
        )
        settings = cfg.episode_settings
        jobs = [(e.group, episode_seed(cfg.seed, e.group, e.index), settings) for e in pending]
        progress = tqdm(total=len(pending), desc="expert episodes", unit="episode")
        with progress, closing(expert_episodes(jobs, cfg.num_workers)) as results:
            for episode, (success, frames) in zip(writer.until_stopped(pending), results, strict=False):
                if success or cfg.keep_failed:  # dropped frames are never written
                    for frame in frames:
                        writer.add_frame(frame)
                writer.finish_episode(episode, success)
                progress.set_postfix(task=episode.group, failed=writer.groups[episode.group].failed)
                progress.update()
    return writer.summaries


def main():
    init_logging()
    disable_progress_bar()  # one bar per saved episode otherwise; the recorder shows its own
    single_threaded_torch()
    accept_deprecated_flags(DEPRECATED_DATASET_FLAGS, "lerobot-hyper-record")
    exit_on_interrupt(record)


if __name__ == "__main__":
    main()
