"""Training loop and CLI: `python3 -m rigless_train.train --config training/configs/X.json`.

Writes into TrainConfig.out_dir: checkpoint.pt (model, optimiser, RNG states, iteration,
sampler state; every checkpoint_every iterations, at the end, on SIGTERM/SIGINT), log.csv (one
row per logged iteration), validation.csv, loss_curves.png and, at the end, model.safetensors.
A run restarted with the same out_dir resumes from checkpoint.pt; the step after a resume is
bit-identical to the uninterrupted run (same device, threads and library versions).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import importlib
import json
import math
import os
import random
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import torch

from rigless_train import export
from rigless_train.config import ModelConfig, dataclass_from_dict, model_config_from_spec
from rigless_train.data_types import PoseDataset, collate
from rigless_train.losses import LossConfig, compute_losses
from rigless_train.model import PoseTransferModel

# A validation callback: (model in eval mode, iteration) → named scalar metrics.
ValidationFn = Callable[[PoseTransferModel, int], dict[str, float]]


@dataclass
class TrainConfig:
    """A training run (JSON config file; unknown keys are rejected)."""

    # Preset name ("paper", "small"), {"preset": name, field: value, ...}, or "warm_start": the
    # ModelConfig stored in the warm_start file.
    model: Any = "small"
    # LossConfig overrides.
    loss: dict[str, Any] = field(default_factory=dict)
    # {"kind": "synthetic" | "package.module:factory", other keys: factory kwargs}.
    data: dict[str, Any] = field(default_factory=lambda: {"kind": "synthetic"})
    # {"kind": "heldout" | "package.module:factory", kwargs} or None; the factory gets
    # (dataset, device, **kwargs) and returns a ValidationFn.
    validation: Optional[dict[str, Any]] = None
    out_dir: str = "runs/default"
    iterations: int = 1000
    batch_size: int = 4
    lr: float = 1e-4
    weight_decay: float = 0.01
    seed: int = 0
    # torch.set_num_threads. 1 by default: on the shared 2-core machines two OpenMP threads
    # competing with other jobs made a step 4× slower than one thread.
    num_threads: int = 1
    # "auto" (CUDA if available), "cpu", "cuda", "cuda:1", ...
    device: str = "auto"
    log_every: int = 10
    checkpoint_every: int = 200
    # 0 disables periodic validation (it still runs at the end when configured).
    validate_every: int = 0
    # Weights file to initialise from on a fresh start (ignored when resuming).
    warm_start: Optional[str] = None
    # Resume from out_dir/checkpoint.pt when it exists.
    resume: bool = True
    # Submodules ("predictor", "encoder", "decoder") kept as they are: no gradient, eval-mode
    # BatchNorm. The stage after the slot-supervised predictor (docs/parts.md) trains the
    # encoder and decoder on a frozen predictor.
    freeze: list[str] = field(default_factory=list)
    # Submodules re-initialised after warm_start (a fresh start only): an encoder and decoder
    # that never saw the characters held out of the warm-start file's training.
    reinit: list[str] = field(default_factory=list)
    # Gradients are rescaled to at most this global L2 norm (0 disables). The first default
    # run diverged at lr 3e-4 without it: a few fragmented-part batches gave huge edge-loss
    # gradients that threw the skinning predictor off.
    grad_clip_norm: float = 1.0


def load_config(path: str | os.PathLike[str]) -> TrainConfig:
    with open(path, encoding="utf-8") as f:
        return dataclass_from_dict(TrainConfig, json.load(f), f"training config {path}")


def _import(spec: str) -> Callable[..., Any]:
    module, _, name = spec.partition(":")
    if not name:
        raise ValueError(f"expected 'package.module:function', got {spec!r}")
    return getattr(importlib.import_module(module), name)


def make_dataset(spec: dict[str, Any]) -> PoseDataset:
    spec = dict(spec)
    kind = spec.pop("kind", "synthetic")
    if kind == "synthetic":
        from rigless_train.synthetic import SyntheticDataset

        return SyntheticDataset(**spec)
    return _import(kind)(**spec)


def heldout_validation(
    dataset: PoseDataset, device: torch.device, num_samples: int = 8, seed: int = 1_000_003
) -> ValidationFn:
    """Reconstruction error on fixed samples: MVE (mean vertex distance, % of height) of the
    model and of the analytic baseline (T^s applied to the target's predicted parts)."""
    samples = [dataset.sample(i % len(dataset), seed + i) for i in range(num_samples)]

    @torch.no_grad()
    def validate(model: PoseTransferModel, iteration: int) -> dict[str, float]:
        errors, analytic = [], []
        for s in samples:
            b = collate([s], device)
            src = model.encode_rest(b.source.graph)
            tgt = model.encode_rest(b.target.graph)
            result = model.transfer(src, b.source_posed, tgt)
            base = model.apply_transforms(tgt, model.attach_absent(
                model.source_presence(src), tgt.centres, result.source_transforms))
            errors.append((result.vertices - b.target_posed).norm(dim=1).mean().item())
            analytic.append((base - b.target_posed).norm(dim=1).mean().item())
        return {"mve": 100 * float(np.mean(errors)), "mve_analytic": 100 * float(np.mean(analytic))}

    return validate


def make_validation(
    spec: Optional[dict[str, Any]], dataset: PoseDataset, device: torch.device
) -> Optional[ValidationFn]:
    if spec is None:
        return None
    spec = dict(spec)
    kind = spec.pop("kind", "heldout")
    factory = heldout_validation if kind == "heldout" else _import(kind)
    return factory(dataset, device, **spec)


class EpochSampler:
    """Visits the dataset in a fresh permutation per epoch; each draw also yields a sample
    seed. Its whole state is (epoch, position), so resuming is exact."""

    def __init__(self, length: int, seed: int) -> None:
        if length <= 0:
            raise ValueError("dataset is empty")
        self.length, self.seed = length, seed
        self.epoch, self.position = 0, 0
        self._perm = self._permutation()

    def _permutation(self) -> np.ndarray:
        return np.random.default_rng([self.seed, self.epoch]).permutation(self.length)

    def next(self) -> tuple[int, int]:
        if self.position == self.length:
            self.epoch, self.position = self.epoch + 1, 0
            self._perm = self._permutation()
        index = int(self._perm[self.position])
        seed = int(np.random.SeedSequence([self.seed, self.epoch, self.position]).generate_state(1)[0])
        self.position += 1
        return index, seed

    def state_dict(self) -> dict[str, int]:
        return {"epoch": self.epoch, "position": self.position, "length": self.length,
                "seed": self.seed}  # fmt: skip

    def load_state_dict(self, state: dict[str, int]) -> None:
        if state["length"] != self.length or state["seed"] != self.seed:
            raise ValueError(f"sampler state is for length {state['length']} seed {state['seed']}, "
                             f"dataset has length {self.length} seed {self.seed}")
        self.epoch, self.position = state["epoch"], state["position"]
        self._perm = self._permutation()


def _rng_state() -> dict[str, Any]:
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def _set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


class Trainer:
    """One training run; `step()` is one optimiser step, `run()` the whole loop."""

    def __init__(
        self,
        cfg: TrainConfig,
        dataset: Optional[PoseDataset] = None,
        validate: Optional[ValidationFn] = None,
    ) -> None:
        self.cfg = cfg
        torch.set_num_threads(cfg.num_threads)
        self.device = resolve_device(cfg.device)
        self.out_dir = Path(cfg.out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        if cfg.model == "warm_start":
            if not cfg.warm_start:
                raise ValueError('model "warm_start" needs a warm_start weights file')
            self.model_cfg: ModelConfig = export.read_weights(cfg.warm_start)[0]
        else:
            self.model_cfg = model_config_from_spec(cfg.model)
        self.loss_cfg: LossConfig = dataclass_from_dict(LossConfig, cfg.loss, "loss config")
        self.dataset = dataset if dataset is not None else make_dataset(cfg.data)
        self.validate = validate or make_validation(cfg.validation, self.dataset, self.device)
        torch.manual_seed(cfg.seed)
        np.random.seed(cfg.seed)
        random.seed(cfg.seed)
        self.model = PoseTransferModel(self.model_cfg).to(self.device)
        for name in cfg.freeze + cfg.reinit:
            if name not in ("predictor", "encoder", "decoder"):
                raise ValueError(f"freeze/reinit: unknown submodule {name!r}")
        frozen = {id(p) for name in cfg.freeze for p in getattr(self.model, name).parameters()}
        for p in self.model.parameters():
            p.requires_grad_(id(p) not in frozen)
        self.trainable = [p for p in self.model.parameters() if id(p) not in frozen]
        self.optimizer = torch.optim.AdamW(self.trainable, lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.sampler = EpochSampler(len(self.dataset), cfg.seed)
        self.iteration = 0
        self._stop = False
        if cfg.resume and self.checkpoint_path.exists():
            self.load_checkpoint(self.checkpoint_path)
        elif cfg.warm_start:
            export.load_weights(self.model, cfg.warm_start)
            fresh = PoseTransferModel(self.model_cfg).to(self.device)
            for name in cfg.reinit:
                getattr(self.model, name).load_state_dict(getattr(fresh, name).state_dict())

    @property
    def checkpoint_path(self) -> Path:
        return self.out_dir / "checkpoint.pt"

    def train_mode(self) -> None:
        self.model.train()
        for name in self.cfg.freeze:
            getattr(self.model, name).eval()

    def step(self) -> dict[str, float]:
        self.train_mode()
        samples = [self.dataset.sample(*self.sampler.next()) for _ in range(self.cfg.batch_size)]
        batch = collate(samples, self.device)
        losses = compute_losses(self.model, batch, self.loss_cfg)
        self.optimizer.zero_grad(set_to_none=True)
        losses["total"].backward()
        if self.cfg.grad_clip_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.trainable, self.cfg.grad_clip_norm)
        self.optimizer.step()
        self.iteration += 1
        return {k: float(v.detach()) for k, v in losses.items()}

    def save_checkpoint(self, path: Optional[Path] = None) -> None:
        path = path or self.checkpoint_path
        state = {
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "rng": _rng_state(),
            "iteration": self.iteration,
            "sampler": self.sampler.state_dict(),
            "model_config": self.model_cfg.to_json(),
            "train_config": dataclasses.asdict(self.cfg),
        }
        tmp = path.with_name(path.name + ".tmp")
        torch.save(state, tmp)
        os.replace(tmp, path)

    def load_checkpoint(self, path: Path) -> None:
        state = torch.load(path, map_location=self.device)
        if ModelConfig.from_json(state["model_config"]) != self.model_cfg:
            raise ValueError(f"{path} was written for model {state['model_config']}, "
                             f"the config asks for {self.model_cfg.to_json()}")
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.sampler.load_state_dict(state["sampler"])
        self.iteration = int(state["iteration"])
        rng = state["rng"]
        rng["torch"] = rng["torch"].cpu()
        if "cuda" in rng:
            rng["cuda"] = [s.cpu() for s in rng["cuda"]]
        _set_rng_state(rng)

    def run_validation(self) -> dict[str, float]:
        """Runs the callback in eval mode without disturbing the RNG streams of training."""
        if self.validate is None:
            return {}
        rng = _rng_state()
        self.model.eval()
        try:
            metrics = self.validate(self.model, self.iteration)
        finally:
            self.train_mode()
            _set_rng_state(rng)
        _append_csv(self.out_dir / "validation.csv", {"iteration": self.iteration, **metrics})
        print(f"validation it {self.iteration}: "
              + " ".join(f"{k} {v:.4g}" for k, v in metrics.items()), flush=True)
        return metrics

    def export(self, path: Optional[Path] = None) -> Path:
        path = path or self.out_dir / "model.safetensors"
        summary = {"data": self.dataset.summary(), "iterations": self.iteration,
                   "batch_size": self.cfg.batch_size, "lr": self.cfg.lr}  # fmt: skip
        export.export_weights(self.model, path, summary)
        return path

    def request_stop(self, *_: Any) -> None:
        self._stop = True

    def run(self) -> None:
        cfg = self.cfg
        previous = {s: signal.signal(s, self.request_stop) for s in (signal.SIGTERM, signal.SIGINT)}
        _truncate_csv(self.out_dir / "log.csv", self.iteration)
        _truncate_csv(self.out_dir / "validation.csv", self.iteration)
        start_iteration, start_time = self.iteration, time.perf_counter()
        window_start, window_iterations = start_time, 0
        try:
            while self.iteration < cfg.iterations and not self._stop:
                losses = self.step()
                window_iterations += 1
                if self.iteration % cfg.log_every == 0 or self.iteration == cfg.iterations:
                    now = time.perf_counter()
                    rate = window_iterations / max(now - window_start, 1e-9)
                    window_start, window_iterations = now, 0
                    eta = (cfg.iterations - self.iteration) / max(rate, 1e-9)
                    row = {"iteration": self.iteration, "it_per_s": rate, **losses}
                    _append_csv(self.out_dir / "log.csv", row)
                    terms = " ".join(f"{k} {v:.4g}" for k, v in losses.items())
                    print(f"it {self.iteration}/{cfg.iterations} {terms} | {rate:.3g} it/s | "
                          f"ETA {_duration(eta)}", flush=True)
                if cfg.validate_every and self.iteration % cfg.validate_every == 0:
                    self.run_validation()
                if self.iteration % cfg.checkpoint_every == 0:
                    self.save_checkpoint()
                    plot_losses(self.out_dir / "log.csv", self.out_dir / "loss_curves.png")
        finally:
            self.save_checkpoint()
            for s, handler in previous.items():
                signal.signal(s, handler)
        if self.iteration >= cfg.iterations:
            if self.validate is not None and not (
                cfg.validate_every and self.iteration % cfg.validate_every == 0
            ):
                self.run_validation()
            path = self.export()
            print(f"exported {path}", flush=True)
        plot_losses(self.out_dir / "log.csv", self.out_dir / "loss_curves.png")
        done = self.iteration - start_iteration
        print(f"{'stopped' if self._stop else 'finished'} at iteration {self.iteration} "
              f"({done} iterations in {_duration(time.perf_counter() - start_time)})", flush=True)


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(seconds)
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def _truncate_csv(path: Path, last_iteration: int) -> None:
    """Drops rows logged after the checkpoint we resume from (they will be logged again)."""
    if not path.exists():
        return
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    keep = [r for r in rows if int(r["iteration"]) <= last_iteration]
    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(keep)


def _append_csv(path: Path, row: dict[str, float]) -> None:
    new = not path.exists()
    with open(path, "a", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(row))
        if new:
            writer.writeheader()
        writer.writerow(row)


def plot_losses(csv_path: Path, png_path: Path) -> None:
    """Loss curves (log scale) of every column of log.csv except iteration and it_per_s."""
    if not csv_path.exists():
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(csv_path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    x = [int(r["iteration"]) for r in rows]
    fig, ax = plt.subplots(figsize=(9, 5))
    for name in rows[0]:
        if name in ("iteration", "it_per_s"):
            continue
        y = [max(float(r[name]), 1e-12) for r in rows]
        ax.plot(x, y, label=name, linewidth=2.0 if name == "total" else 1.0)
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("weighted loss")
    ax.legend(fontsize="small", ncol=2)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True, help="JSON TrainConfig")
    parser.add_argument("--out-dir", help="overrides out_dir of the config")
    parser.add_argument("--iterations", type=int, help="overrides iterations of the config")
    parser.add_argument(
        "--export-only",
        metavar="WEIGHTS",
        help="do not train: export the run's latest checkpoint to WEIGHTS (.safetensors)",
    )
    args = parser.parse_args(argv)
    cfg = load_config(args.config)
    if args.out_dir:
        cfg.out_dir = args.out_dir
    if args.iterations is not None:
        cfg.iterations = args.iterations
    if args.export_only:
        cfg.resume = True
        trainer = Trainer(cfg)
        if not trainer.checkpoint_path.exists():
            print(f"no checkpoint at {trainer.checkpoint_path}", file=sys.stderr)
            return 1
        path = trainer.export(Path(args.export_only))
        print(f"exported iteration {trainer.iteration} to {path}")
        return 0
    Trainer(cfg).run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
