"""LIBERO support: LeRobot's own `--env.type=libero` made to run offline with the PyPI asset wheels
(`config`), and demo converters into LeRobotDatasets with the Hub's `lerobot/libero` schema (`schema`,
`replay`, `convert`).

`lerobot_hyper_envs.register_env_types()` (called by `import lerobot_policy_hyper`, so by LeRobot's CLIs)
points hf-libero at the config the set-up wrote; see `config.activate`. Importing this package does nothing
else.
"""
