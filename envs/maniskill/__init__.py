"""ManiSkill 3 (SIMPLER-style) support: `--env.type=maniskill3` (`configuration`, `env`) with the observation layouts
of the Bridge and fractal LeRobotDatasets (`formats`), and a recorder of ManiSkill's motion-planning solutions
(`record`). Importing this package registers the env type without importing ManiSkill itself.
"""

from .configuration import ENV_TYPE, ManiSkillEnvConfig

__all__ = ["ENV_TYPE", "ManiSkillEnvConfig"]
