"""Meta-World support: named task splits (`splits`), the scripted-expert demo recorder (`record`), the
multi-task evaluation env `--env.type=mw_multitask` (`configuration`, `env`) and its success plot
(`plot_success`).

`mw_multitask`'s env (`env.MetaworldTaskEnv`) reproduces LeRobot's own Meta-World env (camera, image
orientation, randomisation, task strings of `lerobot-eval --env.type=metaworld`) at a fraction of its
rendering cost, and the recorder records its demos in it.
"""
