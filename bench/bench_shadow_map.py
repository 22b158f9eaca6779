"""Render time and fidelity of mw_multitask's frame against the shadow map's side (one run).

For each shadow map side and policy resolution it renders the same 20 steps of one Meta-World episode with the
cheap settings (`default_render_size`, no multisampling, no reflection pass), resized as the recorder resizes,
and compares every frame with LeRobot's own (480x480, 4x multisampling, 4096 shadow map, resized alike): mean
absolute error out of 255 and PSNR, the tolerance mw_multitask and the recorder are tested to (mean absolute
error < 1, PSNR > 35). Render times are the fastest of interleaved rounds, as ratios against the 1024 map.

    python bench/bench_shadow_map.py
"""

import argparse
from functools import partial

import mujoco
import numpy as np
from common import command_line, print_machine, time_round_robin, write_results

from lerobot_hyper_envs.metaworld.constants import DEFAULT_SHADOW_SIZE, default_render_size
from lerobot_hyper_envs.metaworld.env import make_metaworld_env, resize_single_threaded

BASELINE_SHADOW_SIZE = 1024
STATE = mujoco.mjtState.mjSTATE_INTEGRATION  # positions, velocities and the mocap hand target
LEROBOT_RENDER = {"render_size": 480, "offsamples": 4, "shadowsize": 4096}


class Renderer:
    """One env replaying a fixed episode's first `steps` states, rendering each as mw_multitask does."""

    def __init__(self, task: str, render_size: int, offsamples: int, shadowsize: int, steps: int, seed: int):
        self.env = make_metaworld_env(task, render_size, offsamples, shadowsize, episode_length=500)
        self.env.seed(seed)
        self.env.reset()
        actions = np.random.default_rng(seed).uniform(-1, 1, (steps, 4))
        self.states = []
        for action in actions:
            self.env.step(action)
            state = np.empty(mujoco.mj_stateSize(self.env.model, STATE))
            mujoco.mj_getState(self.env.model, self.env.data, state, STATE)
            self.states.append(state)
        viewer = self.env.mujoco_renderer._get_viewer("rgb_array")
        viewer.scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0

    def frame(self, index: int, size: int) -> np.ndarray:
        state = self.states[index]
        mujoco.mj_setState(self.env.model, self.env.data, state, STATE)
        mujoco.mj_forward(self.env.model, self.env.data)
        self.env.mujoco_renderer.viewer.make_context_current()
        return resize_single_threaded(np.flip(self.env.render(), (0, 1)), size)

    def frames(self, size: int) -> np.ndarray:
        return np.stack([self.frame(i, size) for i in range(len(self.states))]).astype(np.float64)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", default="button-press-topdown-v3")
    parser.add_argument("--image_sizes", default="64,128")
    parser.add_argument("--shadow_sizes", default="1024,512,256")
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print_machine()
    rows = []
    for size in (int(s) for s in args.image_sizes.split(",")):
        reference = Renderer(args.task, steps=args.steps, seed=0, **LEROBOT_RENDER).frames(size)
        renderers = {
            shadow: Renderer(args.task, default_render_size(size), 0, shadow, args.steps, seed=0)
            for shadow in (int(s) for s in args.shadow_sizes.split(","))
        }
        render_first = {shadow: partial(renderer.frame, 0, size) for shadow, renderer in renderers.items()}
        times = time_round_robin(
            render_first,
            repeats=args.repeats * args.steps,
        )
        for shadow, renderer in renderers.items():
            error = renderer.frames(size) - reference
            row = {
                "image_size": size,
                "render_size": default_render_size(size),
                "shadow_size": shadow,
                "ms_per_frame": 1e3 * times[shadow]["min"],
                "ms_per_frame_median": 1e3 * times[shadow]["median"],
                "vs_1024": times[BASELINE_SHADOW_SIZE]["min"] / times[shadow]["min"],
                "mean_abs_error": float(np.abs(error).mean()),
                "psnr": float(10 * np.log10(255**2 / (error**2).mean())),
            }
            rows.append(row)
            print(
                f"{size:4d} px (render {row['render_size']}), shadow map {shadow:5d}: "
                f"{row['ms_per_frame']:6.1f} ms per frame ({row['vs_1024']:.2f}x the 1024 map's speed), "
                f"mean abs error {row['mean_abs_error']:.3f}, PSNR {row['psnr']:.1f} dB"
            )
    write_results(
        "shadow_map",
        command_line("bench_shadow_map.py"),
        {"settings": {**vars(args), "default_shadow_size": DEFAULT_SHADOW_SIZE}, "rows": rows},
    )


if __name__ == "__main__":
    main()
