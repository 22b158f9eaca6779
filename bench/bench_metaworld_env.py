"""Episodes per minute of `--env.type=mw_multitask` against LeRobot's own `--env.type=metaworld` (one run).

Both envs are evaluated by LeRobot's own `eval_policy` (what `lerobot-eval` runs per task) with the same
policy, Meta-World's scripted expert, acting on each sub-env's state, and the same seeds, task list and batch
size. LeRobot's env renders 480x480 frames at Meta-World's default quality; `mw_multitask` renders what a 128
px policy needs (defaults: 256 px render resized to 128, no multisampling, 1024 shadow map). Each measurement
runs in a fresh process (MuJoCo draws into whichever GL context is current, so the two envs must not share a
process), and the variants alternate round by round so machine load hits all alike. As lerobot-eval does,
videos are recorded of up to 10 episodes per task: LeRobot's env renders every video frame a second time,
`mw_multitask` hands over the frame it observed. The run also times the rollouts alone (no videos), as after a
task's first 10 episodes.

    python bench/bench_metaworld_env.py                  # 2 tasks x 3 episodes, batch 3, 2 rounds,
                                                         # both video modes
    python bench/bench_metaworld_env.py --videos 0       # the rollouts alone
    python bench/bench_metaworld_env.py --tasks=MT10 --n_episodes=2 --batch_size=2 --rounds=1
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
from common import machine_info, write_results

DEFAULT_TASKS = "reach-v3,drawer-close-v3"
SEED = 1000  # lerobot-eval's default --seed
LEROBOT_EVAL_VIDEOS = 10  # episodes per task lerobot-eval records as videos (fixed in lerobot_eval.py)
# Variant -> how its env config is built (LeRobot's config class, or ours with these overrides).
VARIANTS = {
    "lerobot_metaworld": None,
    "mw_multitask": {},
    "mw_multitask_render128": {"render_size": 128},
}


def expert_policy_for(vec_env):
    """A LeRobot policy whose actions are Meta-World's scripted expert on each sub-env's simulator state.

    Both envs keep the Meta-World simulator in `_env` and its expert in `expert_policy`, so this reads the
    state the same way from either. Built per vector env, as it needs the env's sub-envs (SyncVectorEnv).
    """
    from dataclasses import dataclass

    import numpy as np
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.pretrained import PreTrainedPolicy

    @dataclass
    class ExpertConfig(PreTrainedConfig):
        observation_delta_indices = None
        action_delta_indices = None
        reward_delta_indices = None

        def get_optimizer_preset(self):
            raise NotImplementedError

        def get_scheduler_preset(self):
            return None

        def validate_features(self):
            pass

    class ExpertPolicy(PreTrainedPolicy):
        config_class = ExpertConfig
        name = "metaworld_expert"

        def get_optim_params(self):
            return []

        def reset(self):
            pass

        def forward(self, batch):
            raise NotImplementedError

        def predict_action_chunk(self, batch):
            return self.select_action(batch)[:, None]

        def select_action(self, batch):
            actions = [env.expert_policy.get_action(env._env._get_obs()) for env in vec_env.envs]
            return torch.from_numpy(np.clip(np.stack(actions), -1, 1).astype(np.float32))

    return ExpertPolicy(ExpertConfig(device="cpu"))


def run_worker(
    variant: str, tasks: str, n_episodes: int, batch_size: int, videos: int, videos_dir: Path
) -> dict:
    """One evaluation of one variant in this process; returns its timings and successes."""
    from lerobot.envs import factory
    from lerobot.envs.configs import MetaworldEnv
    from lerobot.processor import PolicyProcessorPipeline
    from lerobot.processor.converters import policy_action_to_transition, transition_to_policy_action
    from lerobot.scripts.lerobot_eval import eval_policy
    from lerobot.utils.random_utils import set_seed

    import lerobot_policy_hyper  # noqa: F401  (registers mw_multitask)
    from lerobot_hyper_envs.metaworld.configuration import MetaworldMultitaskEnvConfig

    overrides = VARIANTS[variant]
    env_cfg = (
        MetaworldEnv(task=tasks)
        if overrides is None
        else MetaworldMultitaskEnvConfig(task=tasks, **overrides)
    )
    identity = PolicyProcessorPipeline(steps=[])
    identity_action = PolicyProcessorPipeline(
        steps=[], to_transition=policy_action_to_transition, to_output=transition_to_policy_action
    )
    set_seed(SEED)  # as lerobot-eval; LeRobot 0.4's env draws positions from NumPy's global RNG
    start = time.perf_counter()
    # Looked up after the config is built: on LeRobot 0.4 building an mw_multitask config routes
    # factory.make_env to it (lerobot_hyper_envs.make_env_routing); a name imported before would be LeRobot's
    # unrouted function.
    envs = factory.make_env(env_cfg, n_envs=batch_size)
    build_s = time.perf_counter() - start
    start = time.perf_counter()
    successes = {}
    with torch.no_grad():
        for group, task_envs in envs.items():
            for task_id, vec_env in task_envs.items():
                info = eval_policy(
                    vec_env,
                    expert_policy_for(vec_env),
                    identity,
                    identity,
                    identity,
                    identity_action,
                    n_episodes=n_episodes,
                    start_seed=SEED,
                    max_episodes_rendered=videos,
                    videos_dir=videos_dir / f"{variant}_{group}_{task_id}",
                )
                successes[f"{group}/{task_id}"] = [episode["success"] for episode in info["per_episode"]]
    eval_s = time.perf_counter() - start
    for task_envs in envs.values():
        for vec_env in task_envs.values():
            vec_env.close()
    return {"build_s": build_s, "eval_s": eval_s, "successes": successes}


def run_in_subprocess(variant: str, videos: int, args, videos_dir: Path) -> dict:
    command = [
        sys.executable,
        __file__,
        f"--worker={variant}",
        f"--tasks={args.tasks}",
        f"--n_episodes={args.n_episodes}",
        f"--batch_size={args.batch_size}",
        f"--videos={videos}",
        f"--videos_dir={videos_dir}",
    ]
    out = subprocess.run(command, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def summarise(runs: list[dict]) -> dict:
    n_episodes = sum(len(s) for s in runs[0]["successes"].values())
    eval_s = statistics.median(run["eval_s"] for run in runs)
    build_s = statistics.median(run["build_s"] for run in runs)
    successes = [s for run in runs for episodes in run["successes"].values() for s in episodes]
    return {
        "episodes_per_min": 60 * n_episodes / eval_s,
        "episodes_per_min_with_env_build": 60 * n_episodes / (eval_s + build_s),
        "eval_s": [run["eval_s"] for run in runs],
        "build_s": [run["build_s"] for run in runs],
        "pc_success": 100 * sum(successes) / len(successes),
        "successes_per_task": {
            task: [run["successes"][task] for run in runs] for task in runs[0]["successes"]
        },
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--tasks", default=DEFAULT_TASKS, help="--env.task of both envs (task names, or splits)"
    )
    parser.add_argument("--n_episodes", type=int, default=3, help="episodes per task")
    parser.add_argument("--batch_size", type=int, default=3, help="sub-envs per task (--eval.batch_size)")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument(
        "--videos",
        type=int,
        nargs="+",
        default=[LEROBOT_EVAL_VIDEOS, 0],
        help="episodes per task recorded as videos: 10 as lerobot-eval does, 0 to time the rollouts alone",
    )
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--worker", choices=list(VARIANTS), help=argparse.SUPPRESS)
    parser.add_argument("--videos_dir", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        result = run_worker(
            args.worker, args.tasks, args.n_episodes, args.batch_size, args.videos[0], args.videos_dir
        )
        print(json.dumps(result))
        return

    baseline = "lerobot_metaworld"
    variants = [baseline] + [v for v in args.variants if v != baseline]
    runs = {(videos, variant): [] for videos in args.videos for variant in variants}
    with tempfile.TemporaryDirectory() as videos_dir:
        for round_index in range(args.rounds):
            for videos, variant in runs:
                run = run_in_subprocess(variant, videos, args, Path(videos_dir))
                runs[videos, variant].append(run)
                print(
                    f"round {round_index + 1}/{args.rounds}, videos {videos}, {variant}: eval "
                    f"{run['eval_s']:.1f} s, "
                    f"env build {run['build_s']:.1f} s",
                    flush=True,
                )
    results = {}
    for videos in args.videos:
        summary = {variant: summarise(runs[videos, variant]) for variant in variants}
        for row in summary.values():
            row["speedup_vs_lerobot"] = row["episodes_per_min"] / summary[baseline]["episodes_per_min"]
            row["speedup_vs_lerobot_with_env_build"] = (
                row["episodes_per_min_with_env_build"] / summary[baseline]["episodes_per_min_with_env_build"]
            )
        results[f"videos_{videos}"] = summary

    print(f"\n{machine_info()}, load average {os.getloadavg()[0]:.1f}")
    print(
        f"tasks={args.tasks}, {args.n_episodes} episodes per task, batch {args.batch_size}, {args.rounds} "
        "rounds, "
        "policy: Meta-World scripted expert"
    )
    for mode, summary in results.items():
        print(
            f"\n{mode.replace('_', ' of ')} episodes per task"
            + (
                " (as lerobot-eval records)"
                if mode == f"videos_{LEROBOT_EVAL_VIDEOS}"
                else " (rollouts alone)"
            )
        )
        print(f"{'env':<24} {'episodes/min':>12} {'speedup':>8} {'with build':>11} {'success %':>10}")
        for variant, row in summary.items():
            print(
                f"{variant:<24} {row['episodes_per_min']:>12.1f} {row['speedup_vs_lerobot']:>7.2f}x "
                f"{row['speedup_vs_lerobot_with_env_build']:>10.2f}x {row['pc_success']:>10.1f}"
            )
    settings = {k: v for k, v in vars(args).items() if k not in ("worker", "videos_dir")}
    write_results(
        "metaworld_env",
        "python bench/bench_metaworld_env.py " + " ".join(sys.argv[1:]),
        {"settings": settings, "load_average": os.getloadavg(), "results": results},
    )


if __name__ == "__main__":
    main()
