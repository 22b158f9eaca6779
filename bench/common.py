"""Shared benchmark plumbing: policies built for one feature set, interleaved timing, machine info, JSON output.

These machines are noisy, so every benchmark times its candidates round-robin in the same process and reports
medians and ratios against a baseline measured in that same run.
"""

import json
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch

import lerobot_policy_hyper  # noqa: F401  (registers the plugin policy types)
from lerobot.configs.types import FeatureType, PolicyFeature

RESULTS_DIR = Path(__file__).parent / "results"


def metaworld_features(image_size: int = 128) -> tuple[dict, dict]:
    """The features of LeRobot's `--env.type=metaworld` / `lerobot-hyper-record` datasets."""
    inputs = {
        "observation.image": PolicyFeature(FeatureType.VISUAL, (3, image_size, image_size)),
        "observation.state": PolicyFeature(FeatureType.STATE, (4,)),
    }
    return inputs, {"action": PolicyFeature(FeatureType.ACTION, (4,))}


def observation_batch(batch_size: int, image_size: int, tasks: list[str], chunk_size: int | None = None) -> dict:
    batch = {
        "observation.image": torch.rand(batch_size, 3, image_size, image_size),
        "observation.state": torch.randn(batch_size, 4),
        "task": [tasks[i % len(tasks)] for i in range(batch_size)],
    }
    if chunk_size is not None:
        batch["action"] = torch.randn(batch_size, chunk_size, 4)
        batch["action_is_pad"] = torch.zeros(batch_size, chunk_size, dtype=torch.bool)
    return batch


def time_round_robin(candidates: dict[str, Callable[[], object]], repeats: int, warmup: int = 2) -> dict[str, float]:
    """Median seconds per call of each candidate, measured interleaved so machine noise hits all alike."""
    for fn in candidates.values():
        for _ in range(warmup):
            fn()
    samples: dict[str, list[float]] = {name: [] for name in candidates}
    for _ in range(repeats):
        for name, fn in candidates.items():
            start = time.perf_counter()
            fn()
            samples[name].append(time.perf_counter() - start)
    return {name: statistics.median(values) for name, values in samples.items()}


def machine_info() -> dict:
    import lerobot

    return {
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": torch.get_num_threads(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "lerobot": lerobot.__version__,
        "device": "cpu",
    }


def write_results(name: str, command: str, results: dict) -> Path:
    RESULTS_DIR.mkdir(exist_ok=True)
    path = RESULTS_DIR / f"{name}.json"
    path.write_text(json.dumps({"command": command, "machine": machine_info(), **results}, indent=2))
    print(f"wrote {path}")
    return path
