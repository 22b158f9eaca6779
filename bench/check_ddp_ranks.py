"""Check that `lerobot-train` under DDP keeps every rank's policy identical, for any policy type.

A drop-in for `lerobot-train` (same arguments) that runs LeRobot's own training loop with an Accelerator that
differs from lerobot-train's only in `find_unused_parameters=False`, so DDP fails at the next step if any
trainable parameter got no gradient. A policy that trains some parameters only on some steps by design
(gen_hyprl's hyplatent stage updates its discriminator every `generator_steps_per_discriminator_step` steps)
is checked with `--find_unused_parameters=true`, lerobot-train's own setting; every run also records which
trainable parameters received a gradient on at least one step, and none may be left out.

When training ends every rank reports a digest of its parameters and of the actions it predicts for a fixed
batch of the dataset's first two instructions. Policies that cache per-instruction generated values (detach's
weights, hyper_lora's adapters, gen_hyprl's decoded policies) also check that the cache equals a fresh
generation and, where values were cached before training, that it was refreshed after it. Rank 0 writes
`<output_dir>/ddp_ranks.json`; the script exits with status 1 if anything differs.

    accelerate launch --multi_gpu --num_processes=2 --num_cpu_threads_per_process=1 --main_process_port=0 \
        bench/check_ddp_ranks.py --policy.type=detach --policy.device=cpu --dataset.repo_id=... --steps=3 ...

(`--multi_gpu` selects accelerate's torchrun launcher; on a CPU-only machine each rank then runs on CPU over
gloo.)
"""

import hashlib
import json
import sys
from pathlib import Path

import torch
import torch.distributed as dist
from accelerate import Accelerator
from accelerate.utils import DistributedDataParallelKwargs, gather_object
from lerobot.scripts import lerobot_train
from lerobot.utils.import_utils import register_third_party_plugins
from torch import Tensor

FIND_UNUSED_FLAG = "--find_unused_parameters="


def digest(tensors) -> str:
    sha = hashlib.sha256()
    for tensor in tensors:
        sha.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return sha.hexdigest()


def fixed_batch(policy, tasks: list[str]) -> dict:
    """One sample of every input feature per instruction (seeded): the same on every rank."""
    generator = torch.Generator().manual_seed(0)
    batch = {
        key: torch.rand(len(tasks), *feature.shape, generator=generator)
        for key, feature in policy.config.input_features.items()
    }
    return {key: value.to(policy.config.device) for key, value in batch.items()} | {"task": list(tasks)}


def as_tensors(value) -> list[Tensor]:
    if isinstance(value, tuple):  # hyper_lora: (W_down, W_up), each a dict over the adapted layers
        return [part[name] for part in value for name in sorted(part)]
    return list(value)  # detach's weights, gen_hyprl's decoded policies: one tensor per layer


def can_act(policy) -> bool:
    # gen_hyprl acts once its hyplatent stage has stored the seen tasks' conditions.
    return bool(getattr(policy.config, "seen_instructions", True))


@torch.no_grad()
def cached_and_fresh(policy, tasks: list[str]) -> tuple[list[Tensor], list[Tensor]] | None:
    """The policy's cached per-instruction values for `tasks`, and the same generated afresh one instruction
    at a time (as the cache generates them: a batched generation rounds differently); None if it caches
    nothing.
    """
    if not can_act(policy):
        return None
    policy.eval()  # generation at inference: no dropout (lerobot-train sets train() again before each step)
    if hasattr(policy, "cached_weights"):
        cached, fresh = policy.cached_weights(tasks), [policy.generate_weights([t]) for t in tasks]
    elif hasattr(policy, "cached_adapters"):
        cached, fresh = policy.cached_adapters(tasks), [policy.generate_adapters([t]) for t in tasks]
    elif hasattr(policy, "cached_policies"):
        cached, fresh = policy.cached_policies(tasks), [policy.policies_for(t) for t in tasks]
    else:
        return None
    fresh_parts = zip(*map(as_tensors, fresh), strict=True)
    return [c.clone() for c in as_tensors(cached)], [torch.cat(part) for part in fresh_parts]


def sync_buffers_from_rank_0(policy) -> None:
    # Buffers such as BatchNorm running statistics are updated per rank between DDP's broadcasts (DDP copies
    # rank 0's at the start of every forward, and rank 0 saves the checkpoint): compare the state DDP defines.
    for buffer in policy.buffers():
        dist.broadcast(buffer, src=0)


def rank_report(policy, batch: dict, before: list[Tensor] | None, trained: set[str]) -> dict:
    sync_buffers_from_rank_0(policy)
    report = {
        "parameters": digest(policy.parameters()),
        "trainable_parameters_without_gradient": sorted(
            name for name, p in policy.named_parameters() if p.requires_grad and name not in trained
        ),
    }
    if can_act(policy):
        report["actions"] = digest([policy.predict_action_chunk(batch)])
    pair = cached_and_fresh(policy, batch["task"])
    if pair is not None:
        cached, fresh = pair
        report["cache_matches_fresh_weights"] = all(
            torch.equal(c, f) for c, f in zip(cached, fresh, strict=True)
        )
        if before is not None:
            report["cache_refreshed_after_training"] = any(
                not torch.equal(c, b) for c, b in zip(cached, before, strict=True)
            )
    return report


class RankCheckAccelerator(Accelerator):
    """Fills the policy's caches when lerobot-train prepares it, and compares the ranks when training ends.

    lerobot-train builds it in place of its own Accelerator, after it has validated its config: building it
    first (its rendezvous is the ranks' first barrier) would let rank 0 create the output directory before the
    other rank checks that it does not exist yet.
    """

    find_unused_parameters = False
    instance: "RankCheckAccelerator | None" = None

    def __init__(self, *args, kwargs_handlers=None, **kwargs):
        # lerobot-train asks for find_unused_parameters=True; the check wants DDP to raise on unused
        # parameters.
        ddp = DistributedDataParallelKwargs(find_unused_parameters=self.find_unused_parameters)
        super().__init__(*args, kwargs_handlers=[ddp], **kwargs)
        RankCheckAccelerator.instance = self

    def prepare(self, *args, **kwargs):
        prepared = super().prepare(*args, **kwargs)
        self.policy = self.unwrap_model(
            prepared[0]
        )  # lerobot-train prepares policy, optimizer, dataloader, ...
        tasks = list(prepared[2].dataset.meta.tasks.index)[:2]
        self.batch = fixed_batch(self.policy, tasks)
        pair = cached_and_fresh(self.policy, tasks)
        self.before = None if pair is None else pair[0]
        self.trained: set[str] = set()
        for name, parameter in self.policy.named_parameters():
            if parameter.requires_grad:
                parameter.register_post_accumulate_grad_hook(lambda _, name=name: self.trained.add(name))
        return prepared

    def end_training(self):
        # Before the process group goes: every rank's report, gathered on every rank.
        report = {
            "rank": self.process_index,
            **rank_report(self.policy, self.batch, self.before, self.trained),
        }
        self.reports = gather_object([report])
        super().end_training()


def main() -> int:
    output_dir = next((arg.split("=", 1)[1] for arg in sys.argv if arg.startswith("--output_dir=")), None)
    if output_dir is None:
        sys.exit("Pass --output_dir=<dir>: the report is written to <dir>/ddp_ranks.json.")
    # Not a lerobot-train argument: take it out before lerobot-train parses the command line.
    flag = next((arg for arg in sys.argv if arg.startswith(FIND_UNUSED_FLAG)), f"{FIND_UNUSED_FLAG}false")
    sys.argv = [arg for arg in sys.argv if arg != flag]
    find_unused = flag.split("=", 1)[1].lower() in ("1", "true", "yes")
    register_third_party_plugins()
    RankCheckAccelerator.find_unused_parameters = find_unused
    lerobot_train.Accelerator = RankCheckAccelerator
    lerobot_train.train()
    accelerator = RankCheckAccelerator.instance
    reports = accelerator.reports
    fields = [key for key in reports[0] if key != "rank"]
    identical = {key: len({str(report[key]) for report in reports}) == 1 for key in fields}
    checks = [value for report in reports for key, value in report.items() if key.startswith("cache_")]
    all_trained = all(not report["trainable_parameters_without_gradient"] for report in reports)
    ok = accelerator.num_processes > 1 and all(identical.values()) and all(checks) and all_trained
    if accelerator.is_main_process:
        result = {
            "num_processes": accelerator.num_processes,
            "backend": accelerator.state.backend,
            "find_unused_parameters": find_unused,
            "identical_across_ranks": identical,
            "ok": ok,
            "ranks": reports,
        }
        Path(output_dir, "ddp_ranks.json").write_text(json.dumps(result, indent=2))
        print(json.dumps(result, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
