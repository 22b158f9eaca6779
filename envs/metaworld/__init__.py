"""Meta-World support: named task splits (`splits`), the scripted-expert demo recorder (`record`), the multi-task
evaluation env `--env.type=mw_multitask` (`configuration`, `env`) and its success plot (`plot_success`).

The recorder reuses LeRobot's own Meta-World env (`lerobot.envs.metaworld.MetaworldEnv`), so recorded demos see the
same camera, image orientation, randomisation and task strings as `lerobot-eval --env.type=metaworld`; `mw_multitask`
reproduces that env at a fraction of its rendering cost.
"""
