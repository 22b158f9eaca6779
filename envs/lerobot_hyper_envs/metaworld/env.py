"""A Meta-World v3 task as a gym env that renders at the policy's resolution, and the vector envs LeRobot
evaluates.

`MetaworldTaskEnv` is LeRobot's Meta-World env (`MetaworldEnv` of `lerobot.envs.metaworld` on LeRobot 0.4.4,
`lerobot.sim.integrations.metaworld` on 0.7) made cheap to evaluate:
the same simulator, camera (corner2 with LeRobot's pose patch, flipped upright), action and observation keys
(`pixels`, `agent_pos`), task strings, step limit, termination at success and
`info["final_info"]["is_success"]`, with these differences:

- it renders `render_size` frames (default: `default_render_size(observation_size)`) instead of 480x480,
  with MuJoCo's multisampling off and a `DEFAULT_SHADOW_SIZE` shadow map instead of 4096, and resizes them to
  `observation_size` with `resize_uint8_hwc`, as the demo recorder resizes LeRobot's frames (`render_size=480`
  is the recorder's pipeline; `render_size=observation_size` renders directly, fastest but with aliased
  edges);
- `obs_type="agent_pos"` skips rendering for policies without cameras, and `full_state=True` adds Meta-World's
  39-d observation as `environment_state` (what the recorder's `--full_state=true` stores);
- `success_ends_episode=False` keeps simulating after success until the step limit (`info["is_success"]`
  at every step, `final_info` at the limit): for RL on Meta-World's dense reward and for recording
  post-success states;
- `instruction_type="unseen_paraphrase"` replaces `task_description` by one of the task's held-out paraphrases
  (`paraphrases.json`), chosen from each episode's seed: the episode seeded s gets paraphrase s mod n. The
  seed, not the sub-env's index, so that any n consecutive episodes cover all n paraphrases whatever the
  batch size (`lerobot-eval` seeds episode i of every task with `--seed` + i), and LeRobot >= 0.7, which
  builds every sub-env alike, chooses the same;
- object and goal positions are drawn from `reset(seed)`, as LeRobot >= 0.6 does, not from NumPy's global
  RNG as LeRobot 0.4.4 does, so an episode depends on its seed only, in any process;
- in LeRobot 0.4.4's vector envs (`replay_after_end=True`), once an episode ends the env replays its last
  transition until the next rollout starts: LeRobot steps every sub-env until the slowest one finishes and
  ignores what follows an episode's end, so simulating and rendering it would be wasted. LeRobot 0.7's vector
  envs never step a finished env and reset only to start an episode, and build it with
  `replay_after_end=False`.
"""

import multiprocessing
import pickle
import threading
from functools import partial

import gymnasium as gym
import mujoco
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector.utils import batch_space
from metaworld.env_dict import ALL_V3_ENVIRONMENTS
from metaworld.types import Task

from lerobot_hyper.images import resize_uint8_hwc
from lerobot_hyper.paraphrases import load_paraphrase_set

from .constants import (
    ACTION_DIM,
    AGENT_POS_DIM,
    DEFAULT_SHADOW_SIZE,
    EPISODE_LENGTH,
    FPS,
    INSTRUCTION_TYPES,
    OBS_TYPES,
    PARAPHRASE_SET,
    RAW_OBS_DIM,
    default_render_size,
)
from .splits import TASK_DESCRIPTIONS, TASK_POLICY_MAPPING

CAMERA = "corner2"
# LeRobot moves corner2 here (the view of https://arxiv.org/pdf/2206.14244); its frames come out upside down.
CAMERA_POSITION = (0.75, 0.075, 0.7)
# The frame a state-only env gives for eval videos when it does not render (videos of nothing, at no cost).
BLANK_FRAME_SIZE = 16
# LeRobot >= 0.6 passes this reset option at the start of every rollout; gymnasium's autoreset passes none.
NEW_ROLLOUT_OPTION = "lerobot_new_rollout"
# As LeRobot's own Meta-World vector envs: the step after an episode's end is an autoreset.
AUTORESET_MODE = gym.vector.AutoresetMode.NEXT_STEP


def make_metaworld_env(task: str, render_size: int, offsamples: int, shadowsize: int, episode_length: int):
    """Meta-World's env for `task` as LeRobot configures it (goal in the observation), positions drawn at
    reset.

    LeRobot builds a `metaworld.MT1` benchmark (sampling 50 goals in a second env, about 2 s) and unfreezes
    the randomisation right after; a task without a fixed goal gives the same env without that cost.
    """
    env_cls = ALL_V3_ENVIRONMENTS[task]
    env = env_cls(render_mode="rgb_array", camera_name=CAMERA, width=render_size, height=render_size)
    data = {"env_cls": env_cls, "rand_vec": None, "partially_observable": False}  # as metaworld.MT1's tasks
    env.set_task(Task(env_name=task, data=pickle.dumps(data)))
    env._freeze_rand_vec = False
    env.seeded_rand_vec = True
    env.max_path_length = episode_length
    env.model.camera(CAMERA).pos[:] = CAMERA_POSITION
    # MuJoCo reads these when it creates the render context, at the first render.
    env.model.vis.quality.offsamples = offsamples
    env.model.vis.quality.shadowsize = shadowsize
    env.model.vis.global_.offwidth = max(env.model.vis.global_.offwidth, render_size)
    env.model.vis.global_.offheight = max(env.model.vis.global_.offheight, render_size)
    return env


def resize_single_threaded(frame: np.ndarray, size: int) -> np.ndarray:
    """`resize_uint8_hwc` on one torch thread: on a busy machine, torch's second intra-op thread waits for a
    free core at every op of this tiny workload (measured 2 ms on one thread, 17-120 ms on two, 2-core
    machine).
    """
    num_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return resize_uint8_hwc(frame, size)
    finally:
        torch.set_num_threads(num_threads)


class MetaworldTaskEnv(gym.Env):
    """One Meta-World v3 task with LeRobot's observation keys, rendered at `observation_size` (see module
    doc)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": FPS}
    render_mode = "rgb_array"

    def __init__(
        self,
        task: str,
        obs_type: str = "pixels_agent_pos",
        full_state: bool = False,
        observation_size: int = 128,
        render_size: int | None = None,
        offsamples: int = 0,
        shadowsize: int = DEFAULT_SHADOW_SIZE,
        episode_length: int = EPISODE_LENGTH,
        success_ends_episode: bool = True,
        render_videos: bool | None = None,
        instruction_type: str = "original",
        replay_after_end: bool = True,
    ):
        super().__init__()
        if task not in TASK_DESCRIPTIONS:
            raise ValueError(
                f"task={task!r} is not a Meta-World v3 task; expected one of {sorted(TASK_DESCRIPTIONS)}."
            )
        if obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type={obs_type!r}: expected one of {OBS_TYPES}.")
        if instruction_type not in INSTRUCTION_TYPES:
            raise ValueError(f"instruction_type={instruction_type!r}: expected one of {INSTRUCTION_TYPES}.")
        self.task = task
        self.task_description = TASK_DESCRIPTIONS[task]
        # The held-out paraphrases episodes cycle through by seed (none: the original instruction throughout).
        self._paraphrases: tuple[str, ...] = ()
        self._paraphrase_index = -1
        if instruction_type == "unseen_paraphrase":
            field = "--env.instruction_type=unseen_paraphrase"
            self._paraphrases = load_paraphrase_set(PARAPHRASE_SET, field).task(task, field).unseen
            self.task_description = self._paraphrases[0]
        self.expert_policy = TASK_POLICY_MAPPING[task]()
        self.obs_type = obs_type
        self.full_state = full_state
        self.observation_size = observation_size
        self.render_size = render_size or default_render_size(observation_size)
        if self.render_size < observation_size:
            raise ValueError(f"render_size={render_size} must be >= observation_size={observation_size}.")
        self._max_episode_steps = episode_length
        self.success_ends_episode = success_ends_episode
        self._succeeded = False  # success reached in this episode
        # What `render()` (eval videos) draws without a camera observation: the camera, or a blank frame.
        self.render_videos = obs_type.startswith("pixels") if render_videos is None else render_videos
        self._env = make_metaworld_env(task, self.render_size, offsamples, shadowsize, episode_length)
        self._frame: np.ndarray | None = None
        self.replay_after_end = replay_after_end
        self._ended: tuple | None = None  # the last transition of an episode that has ended
        # Meta-World's 39-d observation after the last reset or step: what its scripted experts act on.
        self.raw_observation: np.ndarray | None = None

        obs_spaces = {}
        if obs_type.startswith("pixels"):
            obs_spaces["pixels"] = spaces.Box(0, 255, (observation_size, observation_size, 3), dtype=np.uint8)
        if obs_type.endswith("agent_pos"):
            obs_spaces["agent_pos"] = spaces.Box(-1000.0, 1000.0, (AGENT_POS_DIM,), dtype=np.float64)
        if full_state:
            obs_spaces["environment_state"] = spaces.Box(-np.inf, np.inf, (RAW_OBS_DIM,), dtype=np.float64)
        self.observation_space = spaces.Dict(obs_spaces)
        self.action_space = spaces.Box(-1, 1, (ACTION_DIM,), dtype=np.float32)

    def render(self) -> np.ndarray:
        """The current camera frame at `observation_size` (what the policy sees), for eval videos. A
        state-only env (`obs_type="agent_pos"`) renders nothing unless `render_videos`: LeRobot's evaluation
        records videos of 10 episodes per task, and on software OpenGL their frames would cost more than the
        simulation itself.
        """
        if not self.render_videos:
            return np.zeros((BLANK_FRAME_SIZE, BLANK_FRAME_SIZE, 3), dtype=np.uint8)
        return self._camera_frame()

    def _camera_frame(self) -> np.ndarray:
        """The camera at `observation_size`, rendered at most once per step."""
        if self._frame is None:
            viewer = self._env.mujoco_renderer.viewer
            if viewer is None:
                # Meta-World's scenes have no reflective surface: MuJoCo's reflection pass draws nothing
                # visible (frames are bit-identical without it) and costs about 15 % of a frame on software
                # OpenGL.
                viewer = self._env.mujoco_renderer._get_viewer("rgb_array")  # gymnasium makes it lazily
                viewer.scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            # Each env owns a GL context and MuJoCo draws into the current one: with several envs in one
            # process (sub-envs, tasks), another env's context may be current.
            viewer.make_context_current()
            frame = np.flip(self._env.render(), (0, 1))
            if self.render_size != self.observation_size:
                self._frame = resize_single_threaded(frame, self.observation_size)
            else:
                self._frame = frame.copy()
        return self._frame

    def _observation(self, raw_obs: np.ndarray) -> dict[str, np.ndarray]:
        self._frame = None
        self.raw_observation = raw_obs
        observation = {}
        if "pixels" in self.observation_space.spaces:
            observation["pixels"] = self._camera_frame()
        if "agent_pos" in self.observation_space.spaces:
            observation["agent_pos"] = raw_obs[:AGENT_POS_DIM]
        if self.full_state:
            observation["environment_state"] = raw_obs
        return observation

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if self._ended is not None and not (options or {}).get(NEW_ROLLOUT_OPTION):
            # Gymnasium's autoreset of a sub-env whose episode LeRobot's rollout has finished with.
            observation, _, _, _, info = self._ended
            return observation, info
        super().reset(seed=seed)
        self._ended = None
        self._succeeded = False
        if self._paraphrases:
            # Seeded episodes: paraphrase seed mod n; unseeded ones take the next in turn.
            previous = self._paraphrase_index
            self._paraphrase_index = (seed if seed is not None else previous + 1) % len(self._paraphrases)
            self.task_description = self._paraphrases[self._paraphrase_index]
        if seed is not None:
            self._env.seed(seed)
        raw_obs, _ = self._env.reset()
        return self._observation(raw_obs), {"is_success": False}

    def step(self, action: np.ndarray):
        if self._ended is not None:
            return self._ended
        if action.ndim != 1:
            raise ValueError(f"Expected a 1-D action of shape ({ACTION_DIM},), got shape {action.shape}.")
        raw_obs, reward, done, truncated, info = self._env.step(action)
        # As LeRobot's env: success ends the episode; final_info carries the outcome to the rollout.
        is_success = bool(info.get("success", 0))
        self._succeeded |= is_success
        terminated = done or (is_success and self.success_ends_episode)
        info.update({"task": self.task, "done": done, "is_success": is_success})
        if terminated or (truncated and not self.success_ends_episode):
            info["final_info"] = {"task": self.task, "done": bool(done), "is_success": self._succeeded}
        observation = self._observation(raw_obs)
        if self.replay_after_end and (terminated or truncated):
            self._ended = (observation, 0.0, terminated, truncated, info)
        return observation, reward, terminated, truncated, info

    def close(self):
        self._env.close()


class _StartsRolloutOnReset:
    """Marks every explicit reset as the start of a rollout (LeRobot 0.4.4's rollout does not say so
    itself)."""

    def reset(self, *, seed=None, options=None):
        return super().reset(seed=seed, options={**(options or {}), NEW_ROLLOUT_OPTION: True})


class MetaworldSyncVectorEnv(_StartsRolloutOnReset, gym.vector.SyncVectorEnv):
    pass


class MetaworldAsyncVectorEnv(_StartsRolloutOnReset, gym.vector.AsyncVectorEnv):
    pass


class SubEnvInfo:
    """The static attributes of a worker's env, readable in the parent: LeRobot < 0.6 looks for
    `task_description`
    on `env.envs[0]` before it calls it on the sub-envs, an attribute only SyncVectorEnv has."""

    def __init__(self, env: MetaworldTaskEnv):
        self.task = env.task
        self.task_description = env.task_description


# The LazyAsyncVectorEnv whose workers each thread started last (see LazyAsyncVectorEnv).
_STARTED_BY_THREAD: dict[int, "LazyAsyncVectorEnv"] = {}


class LazyAsyncVectorEnv(MetaworldAsyncVectorEnv):
    """A `MetaworldAsyncVectorEnv` (one worker process per sub-env) whose workers start at its first use.

    LeRobot builds every task's vector env before it evaluates the first one, and closes them all only at the
    end: started right away, or kept alive once used, ML45 would hold 50 x n_envs worker processes (about 0.8
    GB each). So workers start at first use, and when a thread starts one task's workers it stops those it
    used for its previous task: LeRobot's evaluation (sequential, or one task at a time per thread with
    --eval.max_parallel_tasks) never returns to a task before its next evaluation round, which restarts them.
    It is an AsyncVectorEnv so that LeRobot's rollout renders videos through `call("render")`.
    """

    def __init__(self, env_fns):
        # AsyncVectorEnv.__init__ would start the workers: set what VectorEnv's API reads, start them later.
        self.env_fns = env_fns
        self.num_envs = len(env_fns)
        probe = env_fns[0]()
        self.envs = [SubEnvInfo(probe)] * self.num_envs
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        self.observation_space = batch_space(probe.observation_space, self.num_envs)
        self.action_space = batch_space(probe.action_space, self.num_envs)
        self.metadata = {**probe.metadata, "autoreset_mode": AUTORESET_MODE}
        self.render_mode = probe.render_mode
        probe.close()
        self.closed = False
        self._workers: MetaworldAsyncVectorEnv | None = None

    def _started(self) -> MetaworldAsyncVectorEnv:
        if self._workers is None:
            thread = threading.get_ident()
            previous = _STARTED_BY_THREAD.get(thread)
            if previous is not None and previous is not self:
                previous.close_extras()
            _STARTED_BY_THREAD[thread] = self
            # forkserver: workers must not inherit the parent's torch threads or GL contexts. They fork from a
            # server that has imported this module once, instead of each importing torch, LeRobot and MuJoCo
            # (~30 s here).
            multiprocessing.set_forkserver_preload([__name__])
            self._workers = MetaworldAsyncVectorEnv(
                self.env_fns, context="forkserver", autoreset_mode=AUTORESET_MODE
            )
        return self._workers

    def reset(self, *, seed=None, options=None):
        return self._started().reset(seed=seed, options=options)

    def step(self, actions):
        return self._started().step(actions)

    def call(self, name: str, *args, **kwargs):
        return self._started().call(name, *args, **kwargs)

    def get_attr(self, name: str):
        return self._started().get_attr(name)

    def close_extras(self, **kwargs):
        if self._workers is not None:
            self._workers.close(**kwargs)
            self._workers = None
        for thread, env in list(_STARTED_BY_THREAD.items()):
            if env is self:
                del _STARTED_BY_THREAD[thread]

    def __del__(self):
        if not getattr(self, "closed", True):
            self.close()


def make_vector_env(task: str, n_envs: int, use_async: bool = False, **env_kwargs) -> gym.vector.VectorEnv:
    """`n_envs` copies of one task's env, stepped in this process or (async) in one worker process each."""
    factories = [partial(MetaworldTaskEnv, task=task, **env_kwargs)] * n_envs
    if use_async and n_envs > 1:
        return LazyAsyncVectorEnv(factories)
    return MetaworldSyncVectorEnv(factories, autoreset_mode=AUTORESET_MODE)
