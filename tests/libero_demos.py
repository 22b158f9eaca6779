"""Write LIBERO demo files (LIBERO's own hdf5 layout) from the LIBERO simulator, for the replay tests.

LIBERO's demos are human teleoperation and cannot be downloaded here, so the tests record their own: a short,
smooth scripted arm motion from one of the task's init states, through LIBERO's `OffScreenRenderEnv` (the env
LIBERO's own data collection uses), with the flattened MuJoCo state saved before each action, as in LIBERO's
files. These motions do not solve the task; they exercise the file format and the simulator replay.
"""

import json
import os

import h5py
import numpy as np

SUITE = "libero_90"


def scripted_actions(steps: int, phase: float) -> np.ndarray:
    """A smooth end-effector motion (relative control, in [-1, 1]) that closes the gripper halfway through."""
    t = np.linspace(0.0, np.pi, steps)
    actions = np.zeros((steps, 7), dtype=np.float32)
    actions[:, 0] = 0.5 * np.sin(t + phase)
    actions[:, 1] = 0.5 * np.cos(t + phase)
    actions[:, 2] = -0.3
    actions[:, 6] = np.where(np.arange(steps) < steps // 2, -1.0, 1.0)
    return actions


def write_libero_demo_file(path, task_id: int = 0, num_demos: int = 2, steps: int = 12) -> str:
    """Write `num_demos` demos of task `task_id` of LIBERO-90 to `path`; returns the task's instruction."""
    from lerobot.envs.libero import get_task_init_states
    from libero.libero import benchmark, get_libero_path
    from libero.libero.envs import OffScreenRenderEnv

    import lerobot_policy_hyper  # noqa: F401  points LIBERO at the set-up's config and assets, as the CLIs do

    suite = benchmark.get_benchmark_dict()[SUITE]()
    task = suite.get_task(task_id)
    bddl = os.path.join(get_libero_path("bddl_files"), task.problem_folder, task.bddl_file)
    init_states = get_task_init_states(suite, task_id)
    env = OffScreenRenderEnv(bddl_file_name=bddl, camera_heights=32, camera_widths=32)
    try:
        with h5py.File(path, "w") as f:
            data = f.create_group("data")
            data.attrs["problem_info"] = json.dumps(
                {
                    "problem_name": task.problem,
                    "domain_name": task.problem_folder,
                    "language_instruction": task.language,
                }
            )
            data.attrs["bddl_file_name"] = bddl
            data.attrs["env_args"] = json.dumps(
                {"env_name": task.name, "env_kwargs": {"bddl_file_name": bddl}}
            )
            for index in range(num_demos):
                env.reset()
                env.set_init_state(init_states[index])
                actions = scripted_actions(steps, phase=index)
                states = []
                for action in actions:
                    states.append(env.sim.get_state().flatten())
                    env.step(action)
                demo = data.create_group(f"demo_{index}")
                demo.create_dataset("actions", data=actions)
                demo.create_dataset("states", data=np.stack(states))
                demo.attrs["num_samples"] = steps
    finally:
        env.close()
    return task.language
