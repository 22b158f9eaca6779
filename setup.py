"""Maps the repository folders onto namespaced import packages (metadata lives in pyproject.toml).

folder           import name              what it holds
lerobot_hyper/   lerobot_hyper            shared hypernetwork core
policies/        lerobot_policy_hyper     the LeRobot policy plugins; LeRobot auto-imports this name
envs/            lerobot_hyper_envs       env plugins, demo recorders, task splits
"""

from setuptools import find_packages, setup

FOLDER_OF_PACKAGE = {"lerobot_hyper": "lerobot_hyper", "lerobot_policy_hyper": "policies", "lerobot_hyper_envs": "envs"}

packages = []
for name, folder in FOLDER_OF_PACKAGE.items():
    packages += [name] + [f"{name}.{sub}" for sub in find_packages(folder)]

setup(packages=packages, package_dir=FOLDER_OF_PACKAGE)
