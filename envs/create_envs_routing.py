"""Make LeRobot 0.4/0.5's `make_env` build registered plugin env configs with their `create_envs`, as LeRobot 0.6 does.

LeRobot < 0.6 builds an unknown env type from `gym_id` + `gym_kwargs` as one vector env of one task, so a multi-task
config could not report every task in one `lerobot-eval`. `route_to_create_envs(cls)` wraps LeRobot's `make_env` once
(and the name the CLIs imported before plugins were loaded) so that instances of any registered class go to
`cfg.create_envs(n_envs, use_async_envs)`; every other config goes to LeRobot's `make_env` unchanged. On LeRobot
>= 0.6 it does nothing.
"""

import functools
import sys

from lerobot.envs.configs import EnvConfig

_ROUTED: list[type] = []
_CLI_MODULES = ("lerobot.scripts.lerobot_eval", "lerobot.scripts.lerobot_train")


def lerobot_builds_envs_with_create_envs() -> bool:
    return "create_envs" in vars(EnvConfig)


def route_to_create_envs(config_cls: type) -> None:
    if lerobot_builds_envs_with_create_envs():
        return
    if config_cls not in _ROUTED:
        _ROUTED.append(config_cls)
    from lerobot.envs import factory

    if getattr(factory.make_env, "routes_create_envs", False):
        return
    lerobot_make_env = factory.make_env

    @functools.wraps(lerobot_make_env)
    def make_env(cfg, n_envs: int = 1, use_async_envs: bool = False, *args, **kwargs):
        if isinstance(cfg, tuple(_ROUTED)):
            if n_envs < 1:
                raise ValueError("`n_envs` must be at least 1")
            return cfg.create_envs(n_envs=n_envs, use_async_envs=use_async_envs)
        return lerobot_make_env(cfg, n_envs, use_async_envs, *args, **kwargs)

    make_env.routes_create_envs = True
    factory.make_env = make_env
    for module_name in _CLI_MODULES:
        module = sys.modules.get(module_name)
        if getattr(module, "make_env", None) is lerobot_make_env:
            module.make_env = make_env
