"""Regenerate the performance tables from bench/results/*.json (never type a number in by hand).

    python bench/make_readme_table.py

Every results/<name>.json has a renderer here; its table replaces the text between `<!-- bench:<name>:start
-->` and `<!-- bench:<name>:end -->` in docs/benchmarks.md or docs/profiling.md (whichever holds the markers),
and states the command that produced it. A JSON without a renderer, or without markers, is an error, so no
result goes unshown.
"""

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
DOCUMENTS = [ROOT / "docs" / "benchmarks.md", ROOT / "docs" / "profiling.md"]
NAMES = {
    "detach": "detach",
    "detach_reference": "detach, plain NCHW path",
    "detach_trunk": "detach's vision trunk alone",
    "detach_bn": "detach, BatchNorm ResNet (folded at inference)",
    "detach_bn_trunk": "its vision trunk alone",
    "detach_bn_unfolded": "detach, BatchNorm ResNet (not folded)",
    "hyper_lora": "hyper_lora",
    "gen_hyprl": "gen_hyprl",
    "act": "ACT",
    "diffusion": "Diffusion Policy",
    "mt_lora": "MT-LoRA (peft)",
    "base": "frozen base (ACT)",
}


def header(data: dict) -> str:
    m = data["machine"]
    load = m.get("load_average_at_start")
    load_text = f", load average {load[0]:.1f} at start" if load else ""
    return (
        f"Measured by `{data['command']}` on {m.get('cpu') or m['machine']} ({m['cpu_count']} torch threads"
        f"{load_text}), torch {m['torch']}, lerobot {m['lerobot']}."
    )


def control_loop_table(data: dict) -> str:
    s = data["settings"]
    rows = [
        header(data),
        "",
        f"`select_action` latency, batch 1, n_action_steps=1, {s['image_size']} px, every call "
        "a full inference (reset() first; generated weights / adapters / decoded policies cached):",
        "",
        "| policy | fastest (ms) | median (ms) | ACT's time / this |",
        "|---|---|---|---|",
    ]
    for name, t in data["select_action_ms"].items():
        rows.append(
            f"| {NAMES.get(name, name)} | {t['min']:.1f} | {t['median']:.1f} | "
            f"{data['speedup_vs_act'][name]:.2f}x |"
        )
    goal, overhead = data["detach_goal"], data["overhead_over_trunk"]
    rows += [
        "",
        f"- detach against ACT: {data['speedup_vs_act']['detach']:.2f}x (goal >= {goal['target']}x: "
        f"{'met' if goal['met'] else 'not met'}); detach's channels-last path against its plain NCHW path: "
        f"{data['detach_speedup_vs_reference']:.2f}x.",
        f"- detach beyond its own vision trunk on the same frame: {100 * overhead['detach']:+.1f} % (goal <= "
        f"{100 * data['overhead_goal']['target']:.0f} %: "
        f"{'met' if data['overhead_goal']['met'] else 'not met'});"
        f" with the BatchNorm ResNet: {100 * overhead['detach_bn']:+.1f} %.",
        f"- BatchNorm folded into the convolutions at inference: {data['folding_speedup']:.2f}x the unfolded "
        "model.",
    ]
    return "\n".join(rows)


def training_table(data: dict) -> str:
    s = data["settings"]
    policies = ["detach", "hyper_lora", "act"]
    rows = [
        header(data),
        "",
        f"One optimiser step (forward + backward + AdamW), {s['image_size']} px; fastest of "
        f"{s['repeats']} interleaved repeats; peak MiB above the resident set before the step (see the "
        "script).",
        "",
        "| batch | distinct instructions | "
        + " | ".join(f"{NAMES[p]} step (s)" for p in policies)
        + " | "
        + " | ".join(f"{NAMES[p]} peak (MiB)" for p in policies)
        + " |",
        "|---|---|" + "---|" * (2 * len(policies)),
    ]
    for row in data["rows"].values():
        steps = " | ".join(
            f"{row['step_s'][p]['min']:.3f}" + ("" if p == "act" else f" ({row['step_over_act'][p]:.2f}x)")
            for p in policies
        )
        memory = " | ".join(f"{row['peak_mib'][p]:.0f}" for p in policies)
        rows.append(f"| {row['batch_size']} | {row['instructions']} | {steps} | {memory} |")
    rows.append("")
    for name, g in data["growth"].items():
        if g["batch_growth"] is not None and g["instruction_growth"] is not None:
            rows.append(
                f"- {NAMES[name]}: step time x{g['batch_growth']:.2f} from batch {min(s['batch_sizes'])} to "
                f"{max(s['batch_sizes'])} (1 instruction); x{g['instruction_growth']:.2f} from "
                f"{min(s['instructions'])} to "
                f"{max(c for c in s['instructions'] if c <= max(s['batch_sizes']))} "
                f"instructions at batch {max(s['batch_sizes'])}."
            )
    goal, e = data["memory_goal"], data["efficiency"]
    rows += [
        f"- detach generates in checkpointed chunks of {data['max_instructions_per_chunk']} instructions: at "
        "batch "
        f"{e['batch_size']} with {e['instructions']} instructions the whole process peaked at "
        f"{goal['process_peak_mib']:.0f} MiB (goal <= {goal['target_mib']}: "
        f"{'met' if goal['met'] else 'not met'}).",
        f"- detach at {e['instructions']} instructions: {e['step_s_per_instruction']:.3f} s per instruction "
        "for "
        f"{e['generation_gflop_per_instruction']:.1f} GFLOP per instruction's generation (forward, "
        "recomputation and "
        f"backward) = {e['achieved_gflops']:.1f} GFLOP/s, against {e['matmul_gflops']:.1f} GFLOP/s for a "
        "float32 "
        f"1024 x 1024 matmul in the same run ({e['achieved_gflops'] / e['matmul_gflops']:.0%}).",
    ]
    return "\n".join(rows)


def weight_generation_table(data: dict) -> str:
    n = data["settings"]["batch_instructions"]
    rows = [
        header(data),
        "",
        "| target MLP (width x hidden layers) | generated parameters | one instruction (ms) | "
        f"relative to {data['default']} (default) | per instruction, {n} generated together (ms) |",
        "|---|---|---|---|---|",
    ]
    for key, row in data["rows"].items():
        rows.append(
            f"| {key.replace('x', ' x ')} | {row['generated_parameters']:,} | "
            f"{row['one_instruction_ms']['min']:.1f} | {row['one_over_default']:.2f}x | "
            f"{row['per_instruction_in_batch_ms']['min']:.1f} |"
        )
    return "\n".join(rows)


def hyper_lora_table(data: dict) -> str:
    s = data["settings"]
    rows = [header(data), ""]
    for variant, row in data["variants"].items():
        p = row["parameters"]
        trainable = {
            "base": "0",
            "hyper_lora": f"{p['hyper_lora_trainable']:,}",
            "mt_lora": f"{p['mt_lora_trainable']:,}",
        }
        rows += [
            f"Base `{variant}` ({p['base_total']:,} parameters, {row['adapted_layers']} adapted layers); "
            "forward "
            f"at batch {s['batch_size']} with {s['instructions']} instructions, select_action at batch 1:",
            "",
            "| policy | trainable parameters | forward (s) | vs base | select_action (ms) | vs base |",
            "|---|---|---|---|---|---|",
        ]
        for name in ("base", "hyper_lora", "mt_lora"):
            rows.append(
                f"| {NAMES[name]} | {trainable[name]} | {row['forward_s'][name]['min']:.3f} | "
                f"{row['forward_ratio'][name]:.2f}x | {1e3 * row['select_action_s'][name]['min']:.1f} | "
                f"{row['select_action_ratio'][name]:.2f}x |"
            )
        rows += [
            "",
            f"Adapter generation for a new instruction: {row['adapter_generation_ms']:.1f} ms; forward goal "
            f"(<= 1.25x base): {'met' if row['forward_goal_met'] else 'not met'}.",
            "",
        ]
    return "\n".join(rows).rstrip()


def metaworld_env_table(data: dict) -> str:
    s = data["settings"]
    rows = [
        header(data),
        "",
        f"Tasks {s['tasks']}, {s['n_episodes']} episodes per task, batch {s['batch_size']}, "
        f"{s['rounds']} rounds, Meta-World's scripted expert as the policy, LeRobot's eval_policy.",
        "",
    ]
    for mode, summary in data["results"].items():
        videos = mode.split("_")[-1]
        rows += [
            f"With {videos} videos per task:",
            "",
            "| env | episodes / min | speedup | with env build | success % |",
            "|---|---|---|---|---|",
        ]
        for variant, row in summary.items():
            rows.append(
                f"| `{variant}` | {row['episodes_per_min']:.1f} | {row['speedup_vs_lerobot']:.2f}x | "
                f"{row['speedup_vs_lerobot_with_env_build']:.2f}x | {row['pc_success']:.1f} |"
            )
        rows.append("")
    return "\n".join(rows).rstrip()


def profile_table(data: dict) -> str:
    rows = [header(data), ""]
    for key, entry in data["profiles"].items():
        name = key.split("/")[0]
        rows += [
            f"**{NAMES.get(name, name)}**, {entry['what']}: {entry['total_ms']:.1f} ms of operator self time "
            "per call",
            "",
            "| operator | self CPU (ms per call) | share |",
            "|---|---|---|",
        ]
        rows += [
            f"| `{op['name']}` | {op['self_ms']:.2f} | {100 * op['share']:.0f}% |" for op in entry["top"]
        ]
        rows.append("")
    rows += [
        "Before/after (detach `select_action`, interleaved in the same run):",
        "",
        "| path | fastest (ms) | median (ms) |",
        "|---|---|---|",
    ]
    for name, t in data["before_after_ms"].items():
        rows.append(f"| {NAMES.get(name, name)} | {t['min']:.1f} | {t['median']:.1f} |")
    rows += ["", f"Speed-up of the optimised path: {data['speedup']:.2f}x."]
    return "\n".join(rows)


def paraphrase_training_table(data: dict) -> str:
    s = data["settings"]
    sizes = (
        f"{s['target_num_hidden_layers']} x {s['target_hidden_dim']} target MLP, {s['token_dim']}-d "
        f"tokens, a {s['win_num_layers']}-layer WIN and T={s['num_refinement_steps']}"
    )
    rows = [
        header(data),
        "",
        f"One optimiser step, MT10 at batch {s['batch_size']}, state only; detach with "
        f"a {sizes}; fastest of {s['repeats']} interleaved repeats, each drawing new paraphrases.",
        "",
        "| policy | instructions per batch | distinct strings (mean) | step (s) | over the original |",
        "|---|---|---|---|---|",
    ]
    for name, row in data["rows"].items():
        policy, variant = name.split("/")
        how = {"original": "original", "per_sample": "a paraphrase per sample (paper)"}.get(
            variant, f"train_paraphrases_per_batch={variant.removeprefix('per_batch_')}"
        )
        rows.append(
            f"| {policy} | {how} | {row['mean_distinct_instructions']:.1f} | "
            f"{row['step_s']['min']:.3f} | {row['over_original']:.2f}x |"
        )
    return "\n".join(rows)


def recording_table(data: dict) -> str:
    s = data["settings"]
    names = {
        "lerobot_env": "LeRobot's Meta-World env (480x480, resized): the baseline",
        "pixels": f"lerobot-hyper-record --image_size={s['image_size']}",
        "pixels_workers": f"lerobot-hyper-record --image_size={s['image_size']} --num_workers=2",
        "state": "lerobot-hyper-record --obs_type=agent_pos --full_state=true",
    }
    rows = [
        header(data),
        "",
        f"Scripted-expert demos of {', '.join(s['tasks'])}, {s['episodes']} episodes each, "
        "written as a LeRobotDataset (images as PNG in the parquet files); from the first reset to the "
        "finished "
        "dataset.",
        "",
        "| path | frames | seconds | frames / s | vs baseline |",
        "|---|---|---|---|---|",
    ]
    for name, row in data["rows"].items():
        rows.append(
            f"| {names[name]} | {row['frames']} | {row['seconds']:.1f} | {row['fps']:.1f} | "
            f"{row['speedup']:.1f}x |"
        )
    rows.append("")
    for name, goal in data["goals"].items():
        rows.append(
            f"- {name}: {goal['speedup']:.1f}x the baseline's frames per second (goal >= "
            f"{goal['target']:.0f}x:"
            f" {'met' if goal['met'] else 'not met'})."
        )
    return "\n".join(rows)


def profile_recording_table(data: dict) -> str:
    modes = list(data["shares"])
    parts = [k for k in data["shares"][modes[0]] if k != "total_s"]
    rows = [
        header(data),
        "",
        "Share of lerobot-hyper-record's time (cProfile, one thread):",
        "",
        "| part | " + " | ".join(modes) + " |",
        "|---|" + "---|" * len(modes),
    ]
    for part in parts:
        rows.append(
            f"| {part} | " + " | ".join(f"{100 * data['shares'][m][part]:.1f} %" for m in modes) + " |"
        )
    return "\n".join(rows)


def shadow_map_table(data: dict) -> str:
    s = data["settings"]
    rows = [
        header(data),
        "",
        f"{s['task']}, {s['steps']} states, each frame resized to the policy's resolution and compared with "
        "LeRobot's frame (480x480, 4x multisampling, 4096 shadow map) resized alike; the package's default "
        f"shadow map: {s['default_shadow_size']}.",
        "",
        "| policy resolution | render size | shadow map | ms per frame (fastest) | speed vs 1024 map | "
        "mean abs error (of 255) | PSNR (dB) |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in data["rows"]:
        rows.append(
            f"| {row['image_size']} | {row['render_size']} | {row['shadow_size']} | "
            f"{row['ms_per_frame']:.1f} | {row['vs_1024']:.2f}x | {row['mean_abs_error']:.3f} | "
            f"{row['psnr']:.1f} |"
        )
    return "\n".join(rows)


RENDERERS = {
    "control_loop": control_loop_table,
    "training": training_table,
    "weight_generation": weight_generation_table,
    "hyper_lora": hyper_lora_table,
    "metaworld_env": metaworld_env_table,
    "profile": profile_table,
    "paraphrase_training": paraphrase_training_table,
    "recording": recording_table,
    "profile_recording": profile_recording_table,
    "shadow_map": shadow_map_table,
}


def main() -> None:
    texts = {path: path.read_text() for path in DOCUMENTS if path.exists()}
    for result in sorted(RESULTS.glob("*.json")):
        name = result.stem
        if name not in RENDERERS:
            raise SystemExit(f"{result} has no renderer in bench/make_readme_table.py: add one.")
        table = RENDERERS[name](json.loads(result.read_text()))
        block = f"<!-- bench:{name}:start -->\n{table}\n<!-- bench:{name}:end -->"
        pattern = re.compile(rf"<!-- bench:{name}:start -->.*?<!-- bench:{name}:end -->", re.S)
        holder = next((path for path, text in texts.items() if pattern.search(text)), None)
        if holder is None:
            raise SystemExit(f"No <!-- bench:{name}:start/end --> markers in {[str(p) for p in DOCUMENTS]}.")
        texts[holder] = pattern.sub(lambda _, block=block: block, texts[holder])
        print(f"updated table '{name}' in {holder.relative_to(ROOT)} from {result.relative_to(ROOT)}")
    for path, text in texts.items():
        path.write_text(text)


if __name__ == "__main__":
    main()
