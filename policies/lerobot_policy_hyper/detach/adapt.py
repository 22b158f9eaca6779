"""`lerobot-hyper-adapt`: few-shot adaptation of a trained detach policy to a new instruction (paper §3.3,
Alg. 2).

The frozen hypernetwork generates initial target weights for the new instruction; only those generated weights
are then tuned by behaviour cloning on K demonstrations (observation encoder and hypernetwork stay frozen).
The result is a normal checkpoint: `lerobot-eval --policy.path=<output_dir>/pretrained_model` acts with the
tuned weights whenever the env's task string is that instruction, and with generated weights for every other
instruction.

Nothing is written until the tuning is done: the checkpoint is then written into a staging folder this run
creates (a hidden sibling of `--output_dir`) and renamed into place, so `--output_dir` either holds a complete
checkpoint or does not exist. On SIGINT / SIGTERM the run stops, writes nothing and exits with 128 + the
signal number; run the command again to start over. A non-finite loss or tuned weight stops it the same way,
before anything is written.

    lerobot-hyper-adapt --policy.path=outputs/train/detach/checkpoints/last/pretrained_model \
        --dataset.repo_id=local/new_task --dataset.root=data/new_task --dataset.episodes='[0,1,2]' \
        --steps=1000 --optimizer.lr=3e-4 --output_dir=outputs/adapt/new_task
"""

import json
import logging
import shutil
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch
from lerobot.configs import parser
from lerobot.configs.default import DatasetConfig
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_pre_post_processors
from lerobot.utils.constants import ACTION
from lerobot.utils.random_utils import set_seed
from tqdm import tqdm

import lerobot_policy_hyper  # noqa: F401  (registers the policy types when run outside LeRobot's CLIs)
from lerobot_hyper.deprecated_flags import accept_deprecated_flags
from lerobot_hyper.errors import ConfigError
from lerobot_hyper.finite import check_finite_loss
from lerobot_hyper.interrupts import exit_on_interrupt, signals_deferred, stop_now
from lerobot_hyper.policy_config import check_dataset_features
from lerobot_hyper.target_mlp import kaiming_rows

from .configuration_detach import DetachConfig
from .modeling_detach import DetachPolicy, action_loss

PRETRAINED_MODEL_DIR = "pretrained_model"
INITIAL_WEIGHTS = ("generated", "scratch")
# The previous release's flags, accepted until the next one.
DEPRECATED_FLAGS = {"--lr": "--optimizer.lr", "--device": "--policy.device"}


@dataclass
class PolicyPathConfig:
    path: str  # a detach checkpoint directory (…/pretrained_model) or a Hub repo id
    # Where the policy runs (default: the checkpoint's own device, as lerobot-train's --policy.device).
    device: str | None = None


@dataclass
class AdaptOptimizerConfig:
    """Adam over the tuned target weights (torch's defaults otherwise)."""

    lr: float = 3e-4


@dataclass
class AdaptConfig:
    policy: PolicyPathConfig
    dataset: DatasetConfig
    output_dir: Path
    # The instruction to adapt to. Default: the dataset's task, if it has exactly one.
    instruction: str | None = None
    optimizer: AdaptOptimizerConfig = field(default_factory=AdaptOptimizerConfig)
    steps: int = 1000
    batch_size: int = 32
    # "generated": start from the hypernetwork's weights for the instruction (the paper's Algorithm 2; for the
    # monolithic baseline, its shared weights); "scratch": from a fresh default initialisation (the
    # from-scratch baseline of the paper's Table 3).
    initial_weights: str = "generated"
    seed: int = 1000
    num_workers: int = 0
    log_freq: int = 100
    extra: dict = field(default_factory=dict)  # free-form notes written to adapt_config.json

    def __post_init__(self):
        if self.initial_weights not in INITIAL_WEIGHTS:
            raise ConfigError(
                f"--initial_weights={self.initial_weights!r}: expected one of {', '.join(INITIAL_WEIGHTS)}."
            )
        for name in ("steps", "batch_size", "log_freq"):
            if getattr(self, name) < 1:
                raise ConfigError(f"--{name}={getattr(self, name)} must be >= 1.")
        if not self.optimizer.lr > 0:
            raise ConfigError(f"--optimizer.lr={self.optimizer.lr} must be > 0.")
        if self.num_workers < 0:
            raise ConfigError(f"--num_workers={self.num_workers} must be >= 0.")


def load_detach_policy(path: str, device: str | None) -> DetachPolicy:
    config = PreTrainedConfig.from_pretrained(path)
    if not isinstance(config, DetachConfig):
        raise ConfigError(
            f"--policy.path={path} is a '{config.type}' checkpoint; lerobot-hyper-adapt needs a detach "
            "checkpoint."
        )
    if device:
        config.device = device
    return DetachPolicy.from_pretrained(path, config=config)


def resolve_instruction(cfg: AdaptConfig, dataset: LeRobotDataset) -> str:
    if cfg.instruction:
        return cfg.instruction
    task_indices = {int(i) for i in dataset.hf_dataset.unique("task_index")}
    tasks = [task for task, row in dataset.meta.tasks.iterrows() if int(row["task_index"]) in task_indices]
    if len(tasks) != 1:
        raise ConfigError(
            f"--instruction is required: the selected episodes have {len(tasks)} tasks {tasks[:5]}, expected "
            "one."
        )
    return tasks[0]


def _check_output_dir(out_dir: Path) -> None:
    if out_dir.exists():
        raise FileExistsError(
            f"--output_dir={out_dir} exists; choose a new directory (nothing is overwritten)."
        )


def adapt(cfg: AdaptConfig) -> Path:
    out_dir = Path(cfg.output_dir)
    _check_output_dir(out_dir)
    set_seed(cfg.seed)
    policy = load_detach_policy(cfg.policy.path, cfg.policy.device)
    preprocessor, postprocessor = make_pre_post_processors(policy.config, pretrained_path=cfg.policy.path)
    meta = LeRobotDatasetMetadata(cfg.dataset.repo_id, root=cfg.dataset.root, revision=cfg.dataset.revision)
    check_dataset_features(policy.config, meta, "detach")
    dataset = LeRobotDataset(
        cfg.dataset.repo_id,
        root=cfg.dataset.root,
        episodes=cfg.dataset.episodes,
        delta_timestamps=resolve_delta_timestamps(policy.config, meta),
        revision=cfg.dataset.revision,
    )
    if len(dataset) == 0:
        raise ConfigError(
            f"--dataset.episodes={cfg.dataset.episodes} selects no frame of {cfg.dataset.repo_id}."
        )
    instruction = resolve_instruction(cfg, dataset)
    loader = torch.utils.data.DataLoader(
        dataset, batch_size=cfg.batch_size, shuffle=True, num_workers=cfg.num_workers, drop_last=False
    )

    policy.eval().requires_grad_(False)
    if cfg.initial_weights == "scratch":
        initial = [rows.to(policy.config.device) for rows in kaiming_rows(policy.target_shape)]
    else:
        with torch.no_grad():
            initial = policy.generate_weights([instruction])
    weights = [torch.nn.Parameter(w.clone()) for w in initial]
    optimizer = torch.optim.Adam(weights, lr=cfg.optimizer.lr)

    def loss_on(batch: dict) -> torch.Tensor:
        batch = preprocessor(batch)
        group = torch.zeros(batch[ACTION].shape[0], dtype=torch.long)  # every sample: the one tuned set
        chunk = policy.action_chunk(batch, weights, [instruction], group)
        return check_finite_loss(action_loss(chunk, batch, policy.config.loss).mean(), "detach adaptation")

    step, first_loss, last_loss = 0, None, None

    def interrupted(signum: int) -> str:
        return (
            f"lerobot-hyper-adapt stopped at step {step} of {cfg.steps}; nothing was written ({out_dir} does "
            "not "
            "exist). Run the same command again to start over."
        )

    with stop_now(interrupted), tqdm(total=cfg.steps, desc=f"adapting to {instruction!r}") as progress:
        while step < cfg.steps:
            for batch in loader:
                loss = loss_on(batch)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                first_loss = first_loss if first_loss is not None else loss.item()
                last_loss = loss.item()
                step += 1
                progress.update(1)
                if step % cfg.log_freq == 0:
                    progress.set_postfix(loss=f"{last_loss:.4f}")
                if step >= cfg.steps:
                    break

    policy.set_adapted_weights(instruction, weights)
    summary = {
        **asdict(cfg),
        "output_dir": str(out_dir),
        "instruction": instruction,
        "num_frames": len(dataset),
        "num_episodes": dataset.num_episodes,
        "first_loss": first_loss,
        "final_loss": last_loss,
    }
    _check_output_dir(out_dir)  # again: another run may have written it meanwhile
    # A staging folder this run creates (its name is unique), renamed into place once complete; signals wait.
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    with signals_deferred():
        staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.", suffix=".staging", dir=out_dir.parent))
        try:
            model_dir = staging / PRETRAINED_MODEL_DIR
            policy.save_pretrained(model_dir)
            preprocessor.save_pretrained(model_dir)
            postprocessor.save_pretrained(model_dir)
            (staging / "adapt_config.json").write_text(json.dumps(summary, indent=2, default=str))
            staging.rename(out_dir)
        except BaseException:
            shutil.rmtree(staging)
            raise
    print(
        f"Adapted {instruction!r} on {dataset.num_episodes} episodes ({len(dataset)} frames), {cfg.steps} "
        "steps: "
        f"loss {first_loss:.4f} -> {last_loss:.4f}. Checkpoint: {out_dir / PRETRAINED_MODEL_DIR}"
    )
    return out_dir / PRETRAINED_MODEL_DIR


@parser.wrap()
def adapt_cli(cfg: AdaptConfig) -> Path:
    return adapt(cfg)


def main() -> None:
    logging.basicConfig(level=logging.INFO)
    accept_deprecated_flags(DEPRECATED_FLAGS, "lerobot-hyper-adapt")
    exit_on_interrupt(adapt_cli)


if __name__ == "__main__":
    main()
