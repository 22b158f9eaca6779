"""ManiSkill 3 (SIMPLER-style) support: `--env.type=maniskill3` (`configuration`, `env`) with the observation
layouts of the Bridge and fractal LeRobotDatasets (`formats`), and a recorder of ManiSkill's motion-planning
solutions (`record`). `lerobot_hyper_envs.register_env_types()` registers the env type; nothing here imports
ManiSkill until an env is built.
"""

from .configuration import ENV_TYPE, ManiSkillEnvConfig

__all__ = ["ENV_TYPE", "ManiSkillEnvConfig"]
