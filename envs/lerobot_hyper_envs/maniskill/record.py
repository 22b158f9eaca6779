"""Record ManiSkill's motion-planning solutions as a LeRobotDataset in the Bridge or fractal layout.

ManiSkill ships scripted solutions (`mani_skill.examples.motionplanning.panda.solutions`) for its tabletop
tasks; those in `tasks.SOLUTIONS` are recorded here (PickCube, PushCube, StackCube, PullCube, PlaceSphere,
LiftPegUpright). They plan in joint space and drive the robot with `pd_joint_pos`. Every planner step is
recorded here: the camera frame and the 8-d state the policy sees under `--env.type=maniskill3` before the
step (same renderer, camera and
`formats.end_effector_state`), and as the action the end-effector motion that step produced, written in
`pd_ee_delta_pose` units (translation / 0.1 m, XYZ-Euler rotation / 0.1 rad, the planner's gripper command),
the action space `--env.type=maniskill3` executes. A step's end-effector motion is what `pd_ee_delta_pose`
aims for, not exactly what its controller then achieves, so replaying the actions open loop drifts.

Seeds: episode k of the i-th task of `tasks.SOLUTIONS` resets with `seed + 10000 * i + k`.

The dataset is written to `<root>.partial` and moved to `--dataset.root` when complete; an interrupted run
(SIGINT, SIGTERM) keeps its finished episodes there and `--resume=true` continues it
(`lerobot_hyper_envs.dataset_writer`).

Example:
    lerobot-hyper-maniskill-record --env.task=PickCube-v1,StackCube-v1 --episodes_per_task=10 \
        --dataset.root=data/ms_bridge
"""

import importlib
import logging
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch
from lerobot.configs import parser
from lerobot.utils.constants import ACTION, OBS_STATE
from lerobot.utils.utils import init_logging

from lerobot_hyper.deprecated_flags import accept_deprecated_flags
from lerobot_hyper.errors import ConfigError
from lerobot_hyper.interrupts import exit_on_interrupt

from ..dataset_writer import (
    DEPRECATED_DATASET_FLAGS,
    DatasetSpec,
    DatasetWriter,
    GroupSummary,
    OutputDatasetConfig,
    SourceEpisode,
    flag_settings,
)
from .env import FPS, first_camera_frame, make_maniskill_env
from .formats import ACTION_DIM, ACTION_NAMES, STATE_DIM, end_effector_state, get_format
from .mplib_numpy2 import restore_removed_copy_into_slot
from .tasks import INSTRUCTIONS, SOLUTIONS, resolve_tasks

SEED_STRIDE = 10_000
POS_SCALE, ROT_SCALE = 0.1, 0.1  # pd_ee_delta_pose's limits for the Panda (metres, radians per step)
PLANNER_STEP_LIMIT = (
    1000  # the solutions take a few hundred steps; ManiSkill's own episode limits are shorter
)


@dataclass
class ManiSkillTasksConfig:
    # Comma list of ManiSkill tasks with a motion-planning solution (tasks.SOLUTIONS): PickCube-v1,
    # PushCube-v1, StackCube-v1, PullCube-v1, PlaceSphere-v1, LiftPegUpright-v1.
    task: str


@dataclass
class ManiSkillRecordConfig:
    env: ManiSkillTasksConfig
    # The dataset written; its repo id defaults to `local/maniskill_<tasks>`.
    dataset: OutputDatasetConfig = field(default_factory=OutputDatasetConfig)
    episodes_per_task: int = 10
    # Observation layout: "bridge" (observation.images.image_0) or "fractal" (observation.images.image).
    obs_format: str = "bridge"
    # Continue the interrupted run of these flags from `<root>.partial`, skipping its finished episodes.
    resume: bool = False
    seed: int = 0
    # Keep episodes the solution did not solve (counted as failed either way).
    keep_failed: bool = False

    def __post_init__(self):
        get_format(self.obs_format)
        tasks = resolve_tasks(self.env.task)
        without = [task for task in tasks if task not in SOLUTIONS]
        if without:
            raise ConfigError(
                f"--env.task: ManiSkill has no motion-planning solution for {without}; tasks with one: "
                f"{', '.join(SOLUTIONS)}."
            )
        if not 1 <= self.episodes_per_task <= SEED_STRIDE:
            raise ConfigError(
                f"--episodes_per_task must be in [1, {SEED_STRIDE}], got {self.episodes_per_task}."
            )
        self.dataset.resolve("local/maniskill_" + "_".join(tasks))


def dataset_features(cfg: ManiSkillRecordConfig) -> dict[str, dict]:
    fmt = get_format(cfg.obs_format)
    return {
        fmt.image_key: {
            "dtype": "video" if cfg.dataset.video else "image",
            "shape": (fmt.height, fmt.width, 3),
            "names": ["height", "width", "channels"],
        },
        OBS_STATE: {"dtype": "float32", "shape": (STATE_DIM,), "names": list(fmt.state_names)},
        ACTION: {"dtype": "float32", "shape": (ACTION_DIM,), "names": list(ACTION_NAMES)},
    }


def end_effector_delta_action(before, after, gripper: float) -> np.ndarray:
    """The `pd_ee_delta_pose` action that moves the TCP pose `before` to `after` (both in the robot's base
    frame).

    pd_ee_delta_pose composes targets as p + dp and q = dq * q (rotation about base-aligned axes, dq from XYZ
    Euler angles), so dp = p_after - p_before and dq = q_after * q_before^-1.
    """
    from mani_skill.utils.geometry.rotation_conversions import matrix_to_euler_angles, quaternion_to_matrix

    delta_p = (after.p - before.p)[0] / POS_SCALE
    rotation = quaternion_to_matrix(after.q) @ quaternion_to_matrix(before.q).transpose(-1, -2)
    delta_r = matrix_to_euler_angles(rotation, "XYZ")[0] / ROT_SCALE
    return np.clip(np.concatenate([delta_p.cpu().numpy(), delta_r.cpu().numpy(), [gripper]]), -1, 1).astype(
        np.float32
    )


class PlannerStepRecorder(gym.Wrapper):
    """Hands the planner the env and keeps, per step, the policy's view before it and the equivalent ee
    action."""

    def __init__(self, env, obs_format: str):
        super().__init__(env)
        self.format = get_format(obs_format)
        self.frames: list[dict] = []
        self.success = False

    def _tcp_at_base(self):
        agent = self.env.unwrapped.agent
        return agent.robot.pose.inv() * agent.tcp.pose

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        self._observation, self.frames, self.success = observation, [], False
        return observation, info

    def step(self, action):
        before = self._tcp_at_base()
        frame = {
            self.format.image_key: first_camera_frame(self._observation),
            OBS_STATE: end_effector_state(self.env.unwrapped.agent, self.format),
        }
        observation, reward, terminated, truncated, info = self.env.step(action)
        frame[ACTION] = end_effector_delta_action(before, self._tcp_at_base(), float(np.asarray(action)[-1]))
        self.frames.append(frame)
        self._observation, self.success = observation, bool(info["success"][0])
        return observation, reward, terminated, truncated, info


def record_task(
    writer: DatasetWriter, task: str, episodes: list[SourceEpisode], cfg: ManiSkillRecordConfig
) -> None:
    """Run the motion planner of `task` for each of its pending source episodes."""
    fmt = get_format(cfg.obs_format)
    # mplib 0.1.1 (the solutions' planner) calls a C-API slot NumPy 2 removed and segfaults building its
    # Planner; this refills the slot before mplib first converts an array (mplib_numpy2.py says how that was
    # found).
    restore_removed_copy_into_slot()
    solve = importlib.import_module(
        f"mani_skill.examples.motionplanning.panda.solutions.{SOLUTIONS[task]}"
    ).solve
    env = PlannerStepRecorder(
        make_maniskill_env(task, "pd_joint_pos", fmt.height, fmt.width, PLANNER_STEP_LIMIT), cfg.obs_format
    )
    try:
        for episode in writer.until_stopped(episodes):
            solve(env, seed=cfg.seed + SEED_STRIDE * list(SOLUTIONS).index(task) + episode.index)
            if env.success or cfg.keep_failed:  # dropped frames are never written
                for frame in env.frames:
                    writer.add_frame({**frame, "task": INSTRUCTIONS[task]})
            writer.finish_episode(episode, env.success)
            logging.info(f"{task} episode {episode.index}: success={env.success}, {len(env.frames)} steps")
    finally:
        env.close()


@parser.wrap()
def record(cfg: ManiSkillRecordConfig) -> list[GroupSummary]:
    tasks = resolve_tasks(cfg.env.task)
    spec = DatasetSpec(
        repo_id=cfg.dataset.repo_id,
        root=cfg.dataset.root,
        fps=FPS,
        features=dataset_features(cfg),
        robot_type="panda",
        use_videos=cfg.dataset.video,
    )
    writer = DatasetWriter(
        "lerobot-hyper-maniskill-record",
        spec,
        flag_settings(cfg),
        cfg.resume,
        cfg.keep_failed,
        title=f"ManiSkill motion-planning demos ({cfg.obs_format} layout)",
        nothing_recorded="The motion planner solved none of {failed} episode(s)",
    )
    episodes = [SourceEpisode(task, k) for task in tasks for k in range(cfg.episodes_per_task)]
    with writer:
        pending = writer.pending(episodes)
        for task in tasks:
            mine = [e for e in pending if e.group == task]
            if mine and not writer.stop_requested:
                record_task(writer, task, mine, cfg)
    return writer.summaries


def main():
    init_logging()
    torch.set_num_threads(1)
    accept_deprecated_flags(DEPRECATED_DATASET_FLAGS, "lerobot-hyper-maniskill-record")
    exit_on_interrupt(record)


if __name__ == "__main__":
    main()
