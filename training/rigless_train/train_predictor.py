"""Slot-supervised training of the skinning predictor: `python3 -m rigless_train.train_predictor
--config training/configs/parts.json`.

The first stage of docs/parts.md §Training: the predictor g_s alone, one trunk pass per rest
mesh, on PartsDataset samples, with
  slot   the cross-entropy of W against the slot targets (the skin weights summed per slot:
         soft where the artist blended, so W learns the blend, not only the argmax);
  smooth the mean over mesh edges of |W_i − W_j|₁ (weights that change slowly along the
         surface do not tear under LBS).
The rest of the network (encoder, decoder) is carried over from `init` unchanged, so the
exported file is a complete model; the decoder is fitted to the new parts afterwards
(rigless_train.finetune_decoder).

Writes into out_dir: checkpoint.pt (every checkpoint_every iterations, at the end and on
SIGTERM/SIGINT; a restart resumes from it), log.csv, validation.csv, config.json and, at the end,
model.safetensors. Validation: per-vertex slot accuracy and mean IoU on characters held out of
training (`validation_include`), on their rest meshes and posed frames.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from rigless_train import export, native, slots
from rigless_train.config import dataclass_from_dict
from rigless_train.graph import collate_graphs, undirected_edges
from rigless_train.model import PoseTransferModel
from rigless_train.parts_data import PartsDataset, PartsSample
from rigless_train.train import resolve_device


@dataclass
class PredictorConfig:
    """A predictor training run (JSON; unknown keys are rejected)."""

    # The complete model to start from (.safetensors): architecture, encoder and decoder.
    init: str = "models/default/model.safetensors"
    # PartsDataset options (AssetDataset options included, e.g. "exclude").
    data: dict[str, Any] = field(default_factory=dict)
    # Held-out characters for validation: glob patterns on asset keys; they are also excluded
    # from `data` (a run cannot validate on what it trains on).
    validation_include: list[str] = field(default_factory=list)
    # Hold out (and validate on) the characters of training/configs/holdout.json.
    holdout: bool = False
    validation_samples: int = 64
    out_dir: str = "runs/parts"
    iterations: int = 6000
    batch_size: int = 8
    lr: float = 1e-3
    # Cosine decay from lr to lr * final_lr_fraction over the run.
    final_lr_fraction: float = 0.05
    weight_decay: float = 0.01
    grad_clip_norm: float = 1.0
    smooth: float = 0.05
    # Re-initialise the predictor instead of starting from init's predictor.
    reinit_predictor: bool = False
    # ModelConfig fields changed from init's (e.g. {"predictor_global_width": 64}): tensors
    # whose shapes still match are copied from init, the others start fresh.
    model_overrides: dict[str, Any] = field(default_factory=dict)
    # Exported with the part template (slot parents and names, docs/parts.md) and this many
    # diffusion steps of W at inference (chosen on held-out characters; re-export to change).
    weight_smoothing_steps: int = 0
    seed: int = 0
    num_threads: int = 1
    device: str = "auto"
    log_every: int = 10
    checkpoint_every: int = 100
    validate_every: int = 500


def load_config(path: str) -> PredictorConfig:
    with open(path, encoding="utf-8") as f:
        return dataclass_from_dict(PredictorConfig, json.load(f), f"predictor config {path}")


def slot_losses(model: PoseTransferModel, samples: list[PartsSample], smooth: float,
                device: torch.device) -> dict[str, torch.Tensor]:
    graph = collate_graphs([s.character.rest.to(device) for s in samples],
                           [s.character.faces.to(device) for s in samples],
                           [s.character.edge_index.to(device) for s in samples])
    logits = model.predictor.logits(graph)
    log_w = torch.log_softmax(logits, dim=1)
    targets = torch.cat([s.targets for s in samples]).to(device)
    per_vertex = -(targets * log_w).sum(dim=1)
    # Mean per mesh, then over meshes: a 3,000-vertex mesh does not outweigh a 300-vertex one.
    ce = torch.stack([per_vertex[a:b].mean() for a, b in zip(graph.offsets[:-1], graph.offsets[1:])])
    w = log_w.exp()
    edges = undirected_edges(graph.edge_index)
    tv = (w[edges[0]] - w[edges[1]]).abs().sum(dim=1).mean()
    total = ce.mean() + smooth * tv
    with torch.no_grad():
        accuracy = (logits.argmax(1) == targets.argmax(1)).float().mean()
    return {"total": total, "slot": ce.mean(), "smooth": tv, "accuracy": accuracy}


def iou_and_accuracy(predicted: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    """(mean IoU over the slots present in either, vertex accuracy) of two label vectors."""
    ious = []
    for k in sorted(set(predicted.tolist()) | set(truth.tolist())):
        p, t = predicted == k, truth == k
        ious.append((p & t).sum() / max((p | t).sum(), 1))
    return float(np.mean(ious)), float((predicted == truth).mean())


class PredictorTrainer:
    def __init__(self, cfg: PredictorConfig) -> None:
        self.cfg = cfg
        torch.set_num_threads(cfg.num_threads)
        torch.manual_seed(cfg.seed)
        self.device = resolve_device(cfg.device)
        self.out_dir = Path(cfg.out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=1))
        self.model = export.load_model(cfg.init, self.device)
        if cfg.model_overrides:
            changed = PoseTransferModel(dataclasses.replace(self.model.cfg, **cfg.model_overrides))
            state = changed.state_dict()
            for name, tensor in self.model.state_dict().items():
                if name in state and state[name].shape == tensor.shape:
                    state[name].copy_(tensor)
            self.model = changed.to(self.device)
        if cfg.reinit_predictor:
            fresh = PoseTransferModel(self.model.cfg)
            self.model.predictor.load_state_dict(fresh.predictor.state_dict())
        data = dict(cfg.data)
        exclude = dict(data.pop("exclude", {}) or {})
        self.validation: Optional[PartsDataset] = None
        include = list(cfg.validation_include)
        if cfg.holdout:
            from rigless_train.holdout import patterns

            include += patterns()
        if include:
            self.validation = PartsDataset(**{**data, "include": include,
                                              "exclude": exclude, "verbose": False})
            for c in self.validation.characters:
                exclude[c.entry.prepared.key] = "held out for validation"
        from rigless_train.data import DEFAULT_EXCLUDE

        self.dataset = PartsDataset(**{**data, "exclude": {**DEFAULT_EXCLUDE, **exclude}})
        params = list(self.model.predictor.parameters())
        self.optimizer = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.iteration = 0
        self._stop = False
        if self.checkpoint_path.exists():
            state = torch.load(self.checkpoint_path, map_location=self.device)
            self.model.load_state_dict(state["model"])
            self.optimizer.load_state_dict(state["optimizer"])
            self.iteration = int(state["iteration"])
            torch.set_rng_state(state["torch_rng"])

    @property
    def checkpoint_path(self) -> Path:
        return self.out_dir / "checkpoint.pt"

    def lr_at(self, iteration: int) -> float:
        c = self.cfg
        t = min(iteration / max(c.iterations, 1), 1.0)
        return c.lr * (c.final_lr_fraction + (1 - c.final_lr_fraction) * 0.5 * (1 + math.cos(math.pi * t)))

    def step(self) -> dict[str, float]:
        self.model.train()
        samples = [self.dataset.sample(self.iteration * self.cfg.batch_size + b, self.cfg.seed)
                   for b in range(self.cfg.batch_size)]
        for g in self.optimizer.param_groups:
            g["lr"] = self.lr_at(self.iteration)
        losses = slot_losses(self.model, samples, self.cfg.smooth, self.device)
        self.optimizer.zero_grad(set_to_none=True)
        losses["total"].backward()
        if self.cfg.grad_clip_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.model.predictor.parameters(), self.cfg.grad_clip_norm)
        self.optimizer.step()
        self.iteration += 1
        return {k: float(v.detach()) for k, v in losses.items()}

    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        if self.validation is None:
            return {}
        self.model.eval()
        rest_iou, rest_acc, posed_iou, posed_acc = [], [], [], []
        for c in self.validation.characters:
            lvl = c.levels[min(1, len(c.levels) - 1)]
            truth = c.targets[lvl.to_original].argmax(1)
            n = self.validation.assets.entries.index(c.entry)
            for posed in (False, True):
                rng = np.random.default_rng([17, n, int(posed)])
                full = (self.validation._full_vertices(rng, n) if posed
                        else c.entry.prepared.rig.full_rest)
                v = np.ascontiguousarray(full[lvl.to_original], np.float32)
                nat = native.load()
                centre, scale = nat.compute_normalization(v)
                x = torch.from_numpy(nat.normalize(v, centre, scale))
                graph = collate_graphs([x.to(self.device)],
                                       [torch.from_numpy(lvl.faces.astype(np.int64)).to(self.device)],
                                       [torch.from_numpy(lvl.edge_index).to(self.device)])
                pred = self.model.predictor.logits(graph).argmax(1).cpu().numpy()
                iou, acc = iou_and_accuracy(pred, truth)
                (posed_iou if posed else rest_iou).append(iou)
                (posed_acc if posed else rest_acc).append(acc)
        self.model.train()
        metrics = {"rest_iou": float(np.mean(rest_iou)), "rest_accuracy": float(np.mean(rest_acc)),
                   "posed_iou": float(np.mean(posed_iou)),
                   "posed_accuracy": float(np.mean(posed_acc))}
        _append_csv(self.out_dir / "validation.csv", {"iteration": self.iteration, **metrics})
        print(f"validation it {self.iteration}: "
              + " ".join(f"{k} {v:.4f}" for k, v in metrics.items()), flush=True)
        return metrics

    def save_checkpoint(self) -> None:
        state = {"model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
                 "iteration": self.iteration, "torch_rng": torch.get_rng_state(),
                 "config": dataclasses.asdict(self.cfg)}
        tmp = self.checkpoint_path.with_name("checkpoint.pt.tmp")
        torch.save(state, tmp)
        tmp.replace(self.checkpoint_path)

    def export(self, path: Optional[Path] = None) -> Path:
        path = path or self.out_dir / "model.safetensors"
        export.with_config(self.model, part_parents=tuple(int(p) for p in slots.SLOT_PARENT),
                           part_names=tuple(s.name for s in slots.SLOTS),
                           weight_smoothing_steps=self.cfg.weight_smoothing_steps)
        summary = {"data": self.dataset.summary(), "stage": "predictor (slots)",
                   "iterations": self.iteration, "batch_size": self.cfg.batch_size,
                   "lr": self.cfg.lr, "init": self.cfg.init}
        export.export_weights(self.model, path, summary)
        return path

    def run(self) -> None:
        cfg = self.cfg
        previous = {s: signal.signal(s, lambda *_: setattr(self, "_stop", True))
                    for s in (signal.SIGTERM, signal.SIGINT)}
        t0, window = time.perf_counter(), time.perf_counter()
        start = self.iteration
        try:
            while self.iteration < cfg.iterations and not self._stop:
                losses = self.step()
                if self.iteration % cfg.log_every == 0:
                    now = time.perf_counter()
                    rate = cfg.log_every / max(now - window, 1e-9)
                    window = now
                    eta = (cfg.iterations - self.iteration) / max(rate, 1e-9)
                    _append_csv(self.out_dir / "log.csv", {"iteration": self.iteration,
                                                          "lr": self.lr_at(self.iteration),
                                                          "it_per_s": rate, **losses})
                    print(f"it {self.iteration}/{cfg.iterations} "
                          + " ".join(f"{k} {v:.4g}" for k, v in losses.items())
                          + f" | {rate:.3g} it/s | ETA {eta / 3600:.2f} h", flush=True)
                if cfg.validate_every and self.iteration % cfg.validate_every == 0:
                    self.validate()
                if self.iteration % cfg.checkpoint_every == 0:
                    self.save_checkpoint()
        finally:
            self.save_checkpoint()
            for s, h in previous.items():
                signal.signal(s, h)
        if self.iteration >= cfg.iterations:
            self.validate()
            print(f"exported {self.export()}", flush=True)
        print(f"{'stopped' if self._stop else 'finished'} at iteration {self.iteration} "
              f"({self.iteration - start} in {(time.perf_counter() - t0) / 60:.1f} min)", flush=True)


def _append_csv(path: Path, row: dict[str, float]) -> None:
    new = not path.exists()
    with open(path, "a", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(row))
        if new:
            writer.writeheader()
        writer.writerow(row)


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True)
    parser.add_argument("--out-dir")
    parser.add_argument("--iterations", type=int)
    parser.add_argument("--export-only", metavar="WEIGHTS")
    parser.add_argument("--smoothing", type=int, help="overrides weight_smoothing_steps")
    args = parser.parse_args(argv)
    cfg = load_config(args.config)
    if args.out_dir:
        cfg.out_dir = args.out_dir
    if args.iterations is not None:
        cfg.iterations = args.iterations
    if args.smoothing is not None:
        cfg.weight_smoothing_steps = args.smoothing
    trainer = PredictorTrainer(cfg)
    if args.export_only:
        print(f"exported iteration {trainer.iteration} to {trainer.export(Path(args.export_only))}")
        return 0
    trainer.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
