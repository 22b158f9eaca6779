"""Probe whether ManiSkill 3 renders here (SAPIEN's Vulkan renderer on a CPU needs Mesa >= 25 lavapipe).

Writes the verdict to the file named by argv[1]: `ok`, or `unavailable: <the error>`. The test suite's
`maniskill` group runs when it says ok and reports the recorded error when it does not (tests/conftest.py).
"""

import sys
from pathlib import Path


def probe() -> str:
    try:
        import gymnasium as gym
        import mani_skill.envs  # noqa: F401  registers the ManiSkill tasks

        env = gym.make(
            "PickCube-v1",
            obs_mode="rgb",
            sim_backend="cpu",
            render_backend="cpu",
            sensor_configs=dict(width=32, height=32),
        )
        obs, _ = env.reset(seed=0)
        image = obs["sensor_data"]["base_camera"]["rgb"]
        env.close()
        if float(image.float().std()) == 0.0:
            return "unavailable: the rendered frame is blank"
        return "ok"
    except Exception as error:  # any failure means "cannot render here"; the message says why
        return f"unavailable: {type(error).__name__}: {error}"


if __name__ == "__main__":
    verdict = probe()
    Path(sys.argv[1]).write_text(verdict + "\n")
    print(f"[setup] ManiSkill renderer: {verdict}")
