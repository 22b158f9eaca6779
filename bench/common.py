"""Shared benchmark plumbing: Meta-World features and batches, interleaved timing, peak memory, machine info,
JSON.

These machines are noisy, so every benchmark times its candidates round-robin in the same process and reports
ratios against a baseline measured in that same run. Other processes only ever add time, so ratios use the
fastest repeat; medians are saved too.
"""

import ctypes
import gc
import json
import os
import platform
import re
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch
from lerobot.configs.types import FeatureType, PolicyFeature

import lerobot_policy_hyper  # noqa: F401  (registers the plugin policy types)

RESULTS_DIR = Path(__file__).parent / "results"


def metaworld_features(image_size: int = 128) -> tuple[dict, dict]:
    """The features of LeRobot's `--env.type=metaworld` / `lerobot-hyper-record` datasets."""
    inputs = {
        "observation.image": PolicyFeature(FeatureType.VISUAL, (3, image_size, image_size)),
        "observation.state": PolicyFeature(FeatureType.STATE, (4,)),
    }
    return inputs, {"action": PolicyFeature(FeatureType.ACTION, (4,))}


def observation_batch(
    batch_size: int, image_size: int, tasks: list[str], chunk_size: int | None = None
) -> dict:
    batch = {
        "observation.image": torch.rand(batch_size, 3, image_size, image_size),
        "observation.state": torch.randn(batch_size, 4),
        "task": [tasks[i % len(tasks)] for i in range(batch_size)],
    }
    if chunk_size is not None:
        batch["action"] = torch.randn(batch_size, chunk_size, 4)
        batch["action_is_pad"] = torch.zeros(batch_size, chunk_size, dtype=torch.bool)
    return batch


def instructions(count: int) -> list[str]:
    """`count` distinct instruction strings of Meta-World's kind (the text encoder tokenises each
    separately)."""
    objects = [
        "the drawer",
        "the door",
        "the window",
        "the button",
        "the puck",
        "the peg",
        "the lever",
        "the faucet",
    ]
    verbs = ["open", "close", "push", "press"]
    return [f"{verbs[i % 4]} {objects[(i // 4) % 8]} (variant {i // 32})" for i in range(count)]


def time_round_robin(
    candidates: dict[str, Callable[[], object]], repeats: int, warmup: int = 2
) -> dict[str, dict[str, float]]:
    """Per candidate: fastest and median seconds per call over `repeats` interleaved rounds."""
    for fn in candidates.values():
        for _ in range(warmup):
            fn()
    samples: dict[str, list[float]] = {name: [] for name in candidates}
    for _ in range(repeats):
        for name, fn in candidates.items():
            start = time.perf_counter()
            fn()
            samples[name].append(time.perf_counter() - start)
    return {name: {"min": min(v), "median": statistics.median(v)} for name, v in samples.items()}


def _status_kib(field: str) -> int:
    return int(re.search(rf"^{field}:\s+(\d+) kB", Path("/proc/self/status").read_text(), re.M).group(1))


def peak_memory_mib(fn: Callable[[], object], absolute: bool = False) -> float:
    """Peak resident memory (MiB) that running `fn` adds above what was resident when it started (Linux).

    Freed heap memory is first handed back to the OS (glibc's malloc_trim; torch's CPU allocator does not
    cache), then the kernel's high-water mark is reset to the current RSS (/proc/self/clear_refs, "5"); the
    peak of the call is VmHWM afterwards minus VmRSS before. It counts everything the call allocates:
    activations, gradients, optimiser state created on the first step, and transient buffers of the kernels.
    With `absolute`, the peak resident set of the whole process during the call instead.
    """
    gc.collect()
    ctypes.CDLL("libc.so.6").malloc_trim(0)
    Path("/proc/self/clear_refs").write_text("5")
    before = _status_kib("VmRSS")
    fn()
    return (_status_kib("VmHWM") - (0 if absolute else before)) / 1024


def matmul_gflops(size: int = 1024, repeats: int = 5) -> float:
    """The CPU's float32 matmul throughput with this process's torch threads: the practical limit of dense
    work."""
    a, b = torch.randn(size, size), torch.randn(size, size)
    a @ b
    start = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2 * size**3 * repeats / (time.perf_counter() - start) / 1e9


def machine_info() -> dict:
    import lerobot
    import transformers

    cpu = next(
        (line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")), ""
    )
    info = {
        "machine": platform.machine(),
        "cpu": cpu or platform.processor(),
        "os_cpu_count": os.cpu_count(),
        "cpu_count": torch.get_num_threads(),
        "load_average_at_start": os.getloadavg(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "lerobot": lerobot.__version__,
        "transformers": transformers.__version__,
        "device": "cpu",
    }
    try:
        import peft

        info["peft"] = peft.__version__
    except ImportError:
        pass
    return info


def print_machine() -> dict:
    info = machine_info()
    print("machine: " + ", ".join(f"{key}={value}" for key, value in info.items()))
    return info


def write_results(name: str, command: str, results: dict) -> Path:
    """bench/results/<name>.json: the command that produced it, the machine, the numbers."""
    RESULTS_DIR.mkdir(exist_ok=True)
    path = RESULTS_DIR / f"{name}.json"
    path.write_text(json.dumps({"command": command, "machine": machine_info(), **results}, indent=2))
    print(f"wrote {path}")
    return path


def command_line(script: str) -> str:
    """The command as typed, for the JSON and the docs table it becomes."""
    return " ".join(["python", f"bench/{script}", *sys.argv[1:]])
