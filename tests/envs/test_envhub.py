"""LeRobot 0.7's view of this package's envs (`lerobot_hyper_envs.envhub`): an env that observes no camera
shows LeRobot's video recorder a frame as its camera, and the env preprocessor drops that frame before the
policy; an env with a camera is left as it is."""

import numpy as np
import pytest
import torch
from lerobot.utils.constants import OBS_ENV_STATE, OBS_IMAGE, OBS_STATE

from lerobot_hyper_envs.cheetah_vel.configuration_cheetah_vel import CheetahVelEnvConfig
from lerobot_hyper_envs.envhub import VIDEO_FRAME, DeferredEnv
from lerobot_hyper_envs.metaworld.configuration import MetaworldMultitaskEnvConfig


def first_env(config) -> DeferredEnv:
    """The env of the config's first task, as LeRobot 0.7 builds it."""
    makes = next(iter(next(iter(config.vector_env_factories(1).values())).values()))
    return DeferredEnv(makes[0])


def first_observations(config, action_dim: int) -> tuple[dict, dict, object]:
    """The first env's observations after a reset and after one zero action, and its observation space."""
    env = first_env(config)
    try:
        observation, _ = env.reset(seed=0)
        stepped, *_ = env.step(np.zeros(action_dim, dtype=np.float32))
    finally:
        env.close()
    return observation, stepped, env.observation_space


def policy_observation(config, with_image: bool) -> dict:
    preprocessor, _ = config.get_env_processors()
    observation = {OBS_STATE: torch.ones(1, 4), OBS_ENV_STATE: torch.ones(1, 39), "task": ["reach"]}
    if with_image:
        observation[OBS_IMAGE] = torch.ones(1, 3, 16, 16)
    return preprocessor(observation)


@pytest.mark.parametrize("render_videos", [False, True])
def test_a_state_only_env_shows_a_video_frame_that_the_policy_never_sees(render_videos):
    config = MetaworldMultitaskEnvConfig(
        task="reach-v3",
        obs_type="agent_pos",
        full_state=True,
        render_videos=render_videos,
        observation_size=32,
    )
    observation, stepped, space = first_observations(config, action_dim=4)
    for frames in (observation, stepped):
        frame = frames[VIDEO_FRAME]
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[-1] == 3
        assert (frame.max() > 0) == render_videos  # blank unless the env is asked to draw
        assert set(frames) == {VIDEO_FRAME, "agent_pos", "environment_state"}
    assert VIDEO_FRAME not in space.spaces  # not an observation of the policy
    seen = policy_observation(config, with_image=True)
    assert OBS_IMAGE not in seen and torch.equal(seen[OBS_STATE], torch.ones(1, 4))


@pytest.mark.parametrize("render_mode", ["rgb_array", None])
def test_cheetah_vel_shows_its_drawn_frame_that_the_policy_never_sees(render_mode):
    config = CheetahVelEnvConfig(task="1", render_size=32, render_mode=render_mode)
    observation, stepped, _ = first_observations(config, action_dim=6)
    for frames in (observation, stepped):
        frame = frames[VIDEO_FRAME]
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[-1] == 3
        # Drawn at the configured size; an env that cannot render shows a blank frame.
        assert (frame.shape[0] == 32 and frame.max() > 0) == (render_mode == "rgb_array")
    assert OBS_IMAGE not in policy_observation(config, with_image=True)


def test_an_env_with_a_camera_keeps_its_own_frames():
    config = MetaworldMultitaskEnvConfig(task="reach-v3", obs_type="pixels_agent_pos", observation_size=32)
    observation, _, _ = first_observations(config, action_dim=4)
    assert observation["pixels"].shape == (32, 32, 3) and observation["pixels"].max() > 0
    assert torch.equal(policy_observation(config, with_image=True)[OBS_IMAGE], torch.ones(1, 3, 16, 16))
