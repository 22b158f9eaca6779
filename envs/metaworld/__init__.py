"""Meta-World support: named task splits (`splits`) and the scripted-expert demo recorder (`record`).

Everything here reuses LeRobot's own Meta-World env (`lerobot.envs.metaworld.MetaworldEnv`), so recorded demos see
the same camera, image orientation, randomisation and task strings as `lerobot-eval --env.type=metaworld`.
"""
