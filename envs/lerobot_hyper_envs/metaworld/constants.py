"""Meta-World's sizes and LeRobot's settings for it, shared by the env, its `--env.type=mw_multitask` config
and the recorder.

Nothing here imports LeRobot: the recorder's and the vector env's worker processes import this module through
the env, and LeRobot's config stack would add about 10 s to each worker's start.
"""

FPS = 80  # LeRobot's Meta-World fps, which the recorder's datasets declare too
ACTION_DIM = 4
AGENT_POS_DIM = 4  # hand xyz + gripper opening: LeRobot's `agent_pos`
RAW_OBS_DIM = 39  # Meta-World's full observation
EPISODE_LENGTH = 500  # Meta-World's max_path_length, LeRobot's step limit
OBS_TYPES = ("pixels_agent_pos", "pixels", "agent_pos")
# The instruction the policy gets: LeRobot's, or one of the task's held-out paraphrases (paraphrases.json).
INSTRUCTION_TYPES = ("original", "unseen_paraphrase")
PARAPHRASE_SET = "metaworld"


# MuJoCo's shadow map side for the cheap render: on software OpenGL filling a 1024 map is a large share of a
# 256 px frame, and with 512 the saved frames are about as close to LeRobot's (4096 map) as with 1024.
# `python bench/bench_shadow_map.py` measures both (its table: docs/profiling.md).
DEFAULT_SHADOW_SIZE = 512


def default_render_size(observation_size: int) -> int:
    """Twice the policy's resolution, at least 256: on software OpenGL a Meta-World frame costs about the same
    up to 256 px (drawing the meshes dominates), and from there the resized frame is within 1/255 mean
    absolute error of LeRobot's 480x480 frame resized alike (tests/envs/metaworld/test_metaworld_env.py,
    tests/envs/metaworld/test_record_metaworld.py).
    """
    return max(2 * observation_size, 256)
