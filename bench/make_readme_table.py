"""Regenerate the README's performance tables from bench/results/*.json (never type a number in by hand).

    python bench/make_readme_table.py     # rewrites the text between the <!-- bench:NAME --> markers in README.md
"""

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"


def detach_table(data: dict) -> str:
    m = data["machine"]
    lat, speed = data["select_action_ms"], data["select_action_speedup_vs_detach"]
    rows = [
        f"Measured by `{data['command']}` on {m['machine']} CPU ({m['cpu_count']} threads), torch {m['torch']}, "
        f"lerobot {m['lerobot']}; medians of interleaved runs.",
        "",
        "| measurement | detach | ACT | Diffusion Policy |",
        "|---|---|---|---|",
        f"| `select_action` latency, batch 1, n_action_steps=1 (ms) | {lat['detach']:.1f} | {lat['act']:.1f} "
        f"| {lat['diffusion']:.1f} |",
        f"| ... relative to detach | 1.00x | {speed['act']:.2f}x | {speed['diffusion']:.2f}x |",
    ]
    for batch_size, row in data["train_step"].items():
        rows.append(
            f"| training step, batch {batch_size} (s) | {row['detach_s']:.3f} | {row['act_s']:.3f} "
            f"({row['detach_over_act']:.2f}x detach/ACT) | |"
        )
    rows += [
        "",
        f"Weight generation for one instruction (once per task): {data['weight_generation_ms']:.1f} ms for "
        f"{data['generated_parameters']:,} generated parameters; encoder + target MLP alone: "
        f"{data['encoder_plus_target_mlp_ms']:.2f} ms. Hypernetwork: {data['hypernetwork_parameters']:,} parameters.",
    ]
    return "\n".join(rows)


TABLES = {"detach": detach_table}


def main() -> None:
    readme_path = ROOT / "README.md"
    readme = readme_path.read_text()
    for name, render in TABLES.items():
        result = RESULTS / f"{name}.json"
        if not result.exists():
            continue
        block = f"<!-- bench:{name}:start -->\n{render(json.loads(result.read_text()))}\n<!-- bench:{name}:end -->"
        pattern = re.compile(rf"<!-- bench:{name}:start -->.*?<!-- bench:{name}:end -->", re.S)
        if not pattern.search(readme):
            raise SystemExit(f"README.md has no <!-- bench:{name}:start/end --> markers")
        readme = pattern.sub(lambda _: block, readme)
        print(f"updated README table '{name}' from {result}")
    readme_path.write_text(readme)


if __name__ == "__main__":
    main()
