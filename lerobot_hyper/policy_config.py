"""The config check every policy of this package runs first: `--policy.path` pointing at another policy type's
checkpoint must fail with a message that names both types, not deep inside a constructor."""

from lerobot.configs.policies import PreTrainedConfig


def check_policy_config(policy_class: type, config: PreTrainedConfig) -> None:
    expected = policy_class.config_class
    if not isinstance(config, expected):
        raise TypeError(
            f"{policy_class.__name__} needs a {expected.__name__}, got {type(config).__name__} (type "
            f"'{getattr(config, 'type', '?')}'): --policy.path must point at a {policy_class.name} checkpoint."
        )
