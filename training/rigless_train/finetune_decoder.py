"""Decoder fine-tuning on cached features: `python3 -m rigless_train.finetune_decoder --config C`.

With the skinning predictor and the mesh encoder frozen (eval mode, exactly as served),
everything the decoder sees (Z^s − Z̄^s, Z̄^t, T^s) and everything its paired losses need (the
target's W, C, rest and ground-truth posed proxy, its Kabsch transforms T^t) is a fixed
function of the sample. The run therefore computes those once per sample into a feature
cache (out_dir/cache.pt) and then trains only the decoder on it for many epochs: an
iteration costs a decoder pass and LBS instead of ~12 trunk passes.

Why this exists: in the joint training the decoder barely moved from its zero-initialised
last layer (residual over T^s): on exact-ground-truth pairs the target's own Kabsch
transforms T^t reach MVE ≈ 5.3 where T^s gives ≈ 8.2, mostly through the translations
(the needed |t^t − t^s| averages ≈ 0.047 of the height, the decoder gave ≈ 0.005). Its
gradient came mostly from the transformation term in ordinary batches and from rare huge
cycle/edge gradients (norms 15–45 against ≲ 1) that gradient clipping then turned into
whole steps; the unpaired terms (cycle, pseudo ground truth) are satisfied by a zero
residual, and the edge term (×100) pulls against the reconstruction. Measured here: with
the edge and transformation terms the held-out MVE stayed at the analytic level, with the
reconstruction alone it fell by ~0.6. Hence the default recipe (configs/decoder-finetune.json):
reconstruction only, the encoder's part layer trained too, noise on the part codes and a
shrunk exported residual (see code_noise, export_residual_scale).

Writes into out_dir: cache.pt (unless `cache` names another file), checkpoint.pt (decoder,
part layer, optimiser, iteration, RNG), log.csv, holdout.csv, config.json, validation.csv
(when configured) and, at the end, model.safetensors (the whole model: predictor and encoder
trunk unchanged). A restarted run resumes from checkpoint.pt; `--export-only W` re-exports.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch
from torch import Tensor

from rigless_train import articulation as art
from rigless_train import export
from rigless_train.config import ModelConfig, dataclass_from_dict
from rigless_train.data_types import PoseDataset, collate
from rigless_train.graph import undirected_edges
from rigless_train.losses import edge_loss, l1, transformation_loss
from rigless_train.model import PoseTransferModel, compose_residual
from rigless_train.train import make_dataset, make_validation, resolve_device


@dataclass
class FinetuneConfig:
    """A decoder fine-tuning run (JSON; unknown keys are rejected)."""

    # Where the frozen model comes from: a train.py checkpoint.pt or a .safetensors file.
    init: str = "runs/default/checkpoint.pt"
    # Dataset spec as in TrainConfig.data (the paired kinds with exact ground truth).
    data: dict[str, Any] = field(default_factory=lambda: {"kind": "synthetic"})
    # ValidationFn spec as in TrainConfig.validation, or None.
    validation: Optional[dict[str, Any]] = None
    out_dir: str = "runs/decoder-finetune"
    # Cached samples (sample i uses dataset index i mod len and seed cache_seed + i); the
    # last `holdout` of them are not trained on and give the held-out loss.
    samples: int = 4000
    holdout: int = 200
    cache_seed: int = 7_000_000
    # Samples from index extension_from on are drawn from this dataset spec instead of
    # `data` (e.g. more of one pair kind); None = all from `data`.
    data_extension: Optional[dict[str, Any]] = None
    extension_from: int = 0
    # Feature cache file (reused by runs that share samples, cache_seed and init);
    # None = out_dir/cache.pt.
    cache: Optional[str] = None
    iterations: int = 20000
    batch_size: int = 16
    lr: float = 1e-3
    weight_decay: float = 0.0
    # Cosine decay from lr to lr * lr_final_fraction over `iterations`.
    lr_final_fraction: float = 0.05
    grad_clip_norm: float = 0.0
    seed: int = 0
    num_threads: int = 1
    device: str = "cpu"
    # Loss weights: reconstruction L1 on the target vertices (optionally averaged with the
    # ground-truth-translation variant of losses.py), transformation term against T^t, edge.
    reconstruction: float = 1.0
    reconstruction_gt_translation: bool = False
    transformation: float = 1.0
    transformation_quaternion: float = 0.5
    edge: float = 100.0
    # Also train the encoder's part layer (Linear + eval-mode BatchNorm affine; the running
    # statistics stay) that turns pooled vertex codes into the part codes Z: Z only feeds
    # the decoder, so W, C and T^s are unchanged.
    train_part_codes: bool = False
    # Gaussian noise (std) on the part codes of the decoder input while training: the frozen
    # encoder's codes of one character move by ~0.07 (mean |ΔZ|, |Z| ~ 1) between its
    # training proxy and the evaluation copy of the same mesh (rest positions equal to
    # 2e-5), and a decoder fitted to exact codes turned that into wrong residuals.
    code_noise: float = 0.0
    # The exported decoder's last layer is multiplied by this (1 = as trained): the translation
    # residual becomes export_residual_scale·δt and the quaternion residual is shrunk before
    # normalisation. Shrinking towards T^s trades held-out fit for robustness to codes the
    # decoder has not seen (chosen on an evaluation set, so report it as such).
    export_residual_scale: float = 1.0
    log_every: int = 100
    checkpoint_every: int = 1000
    validate_every: int = 0


@dataclass
class CachedSample:
    """What the decoder and its paired losses need for one sample (target proxy frame)."""

    inputs: Tensor  # K×(2·code + 7) decoder input [Z^s − Z̄^s, Z̄^t, T^s]
    source_transforms: Tensor  # K×7 T^s
    target_transforms: Tensor  # K×7 T^t (Kabsch of the target's GT posed proxy, its parts)
    rest: Tensor  # N×3 target rest proxy
    weights: Tensor  # N×K target W
    centres: Tensor  # K×3 target C
    posed: Tensor  # N×3 target ground truth
    edges: Tensor  # 2×U undirected edges (local indices)
    # 3×K×encoder_out pooled vertex codes Hᵀ Y of posed source, rest source, rest target
    # (the input of the encoder's part layer; used with train_part_codes).
    pooled: Optional[Tensor] = None
    # K bool: the parts the source has (PoseTransferModel.source_presence); parts it lacks
    # follow their template ancestors before LBS, as served.
    source_present: Optional[Tensor] = None


def load_frozen_model(path: str, device: torch.device) -> PoseTransferModel:
    """The model of a train.py checkpoint or a weights file."""
    if path.endswith(".safetensors"):
        return export.load_model(path, device)
    state = torch.load(path, map_location=device)
    model = PoseTransferModel(ModelConfig.from_json(state["model_config"])).to(device)
    model.load_state_dict(state["model"])
    return model


def part_codes(model: PoseTransferModel, pooled: Tensor) -> Tensor:
    """Z from pooled vertex codes Hᵀ Y (…×K×encoder_out), as MeshEncoder.forward."""
    shape = pooled.shape
    return model.encoder.part(pooled.reshape(-1, shape[-1])).reshape(*shape[:-1], -1)


def _rest(model: PoseTransferModel, graph: Any) -> tuple[Tensor, ...]:
    """W, H, labels, C and pooled codes Hᵀ Y of rest meshes (PoseTransferModel.encode_rest)."""
    weights = model.predictor(graph)
    h = art.part_weights(weights, graph.batch, graph.num_meshes, model.cfg.part_weight_eps)
    pooled = art.pool_parts(h, model.encoder.vertex_codes(graph), graph.offsets)
    centres = art.pool_parts(h, graph.positions, graph.offsets)
    return weights, h, weights.argmax(dim=1), centres, pooled


@torch.no_grad()
def cache_sample(model: PoseTransferModel, dataset: PoseDataset, index: int, seed: int,
                 device: torch.device) -> CachedSample:
    """Runs the frozen predictor and encoder (eval mode) on one paired sample."""
    model.eval()
    s = dataset.sample(index, seed)
    s.unpaired = None
    b = collate([s], device)
    _, src_h, src_labels, _, src_pooled = _rest(model, b.source.graph)
    tgt_w, tgt_h, tgt_labels, tgt_centres, tgt_pooled = _rest(model, b.target.graph)
    src_graph, tgt_graph = b.source.graph, b.target.graph
    t_s, _ = art.analytic_transforms(src_graph.positions, b.source_posed.positions, src_h,
                                     src_labels, src_graph.batch, src_graph.offsets)
    posed_pooled = art.pool_parts(src_h, model.encoder.vertex_codes(b.source_posed),
                                  src_graph.offsets)
    t_t, _ = art.analytic_transforms(tgt_graph.positions, b.target_posed, tgt_h, tgt_labels,
                                     tgt_graph.batch, tgt_graph.offsets)
    pooled = torch.cat([posed_pooled, src_pooled, tgt_pooled])  # 3×K×C
    codes = part_codes(model, pooled)
    inputs = torch.cat([codes[0] - codes[1], codes[2], t_s[0]], dim=-1)
    present = art.present_parts(src_labels, model.cfg.num_parts, src_graph.offsets)[0]
    return CachedSample(inputs.cpu(), t_s[0].cpu(), t_t[0].cpu(), tgt_graph.positions.cpu(),
                        tgt_w.cpu(), tgt_centres[0].cpu(), b.target_posed.cpu(),
                        undirected_edges(tgt_graph.edge_index).cpu(), pooled.cpu(),
                        present.cpu())


def decoder_losses(model: PoseTransferModel, batch: list[CachedSample], cfg: FinetuneConfig,
                   device: torch.device, code_noise: float = 0.0) -> dict[str, Tensor]:
    """Weighted paired losses of the decoder on cached samples, plus "total". code_noise > 0
    adds N(0, code_noise²) to the part codes of the decoder input (not to T^s)."""
    t_s = torch.stack([c.source_transforms for c in batch]).to(device)
    if cfg.train_part_codes:
        codes = part_codes(model, torch.stack([c.pooled for c in batch]).to(device))  # B×3×K×·
        inputs = torch.cat([codes[:, 0] - codes[:, 1], codes[:, 2], t_s], dim=-1)
    else:
        inputs = torch.stack([c.inputs for c in batch]).to(device)
    if code_noise > 0:
        codes = inputs[..., :-7]
        inputs = torch.cat([codes + code_noise * torch.randn_like(codes), inputs[..., -7:]], -1)
    t_t = torch.stack([c.target_transforms for c in batch]).to(device)
    raw = model.decoder(inputs)
    if model.cfg.decoder_residual:
        t_hat = compose_residual(raw, t_s)
    else:
        q = raw[..., 3:]
        t_hat = torch.cat([raw[..., :3], q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)], -1)
    rest = torch.cat([c.rest for c in batch]).to(device)
    weights = torch.cat([c.weights for c in batch]).to(device)
    centres = torch.stack([c.centres for c in batch]).to(device)
    posed = torch.cat([c.posed for c in batch]).to(device)
    offsets = [0]
    for c in batch:
        offsets.append(offsets[-1] + int(c.rest.shape[0]))
    edges = torch.cat([c.edges + lo for c, lo in zip(batch, offsets[:-1])], dim=1).to(device)

    present = (torch.stack([c.source_present for c in batch]).to(device)
               if all(c.source_present is not None for c in batch) else None)

    def lbs(transforms: Tensor) -> Tensor:
        if present is not None:
            transforms = model.attach_absent(present, centres, transforms)
        rot, trans = art.transforms_to_rt(transforms)
        return art.linear_blend_skinning(rest, weights, centres, rot, trans, offsets)

    pred = lbs(t_hat)
    rec = l1(pred, posed)
    if cfg.reconstruction_gt_translation:
        rec = 0.5 * (rec + l1(lbs(torch.cat([t_t[..., :3], t_hat[..., 3:]], -1)), posed))
    out = {
        "reconstruction": cfg.reconstruction * rec,
        "transformation": cfg.transformation * transformation_loss(
            t_hat, t_t, cfg.transformation_quaternion),
        "edge": cfg.edge * edge_loss(pred, rest, edges),
    }
    out["total"] = torch.stack(list(out.values())).sum()
    out["mve"] = 100 * (pred - posed).norm(dim=1).mean().detach()
    out["mve_analytic"] = 100 * (lbs(t_s) - posed).norm(dim=1).mean().detach()
    return out


def _append_csv(path: Path, row: dict[str, float]) -> None:
    new = not path.exists()
    with open(path, "a", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(row))
        if new:
            writer.writeheader()
        writer.writerow(row)


class DecoderFinetuner:
    """One fine-tuning run: `build_cache()`, then `run()`."""

    def __init__(self, cfg: FinetuneConfig, dataset: Optional[PoseDataset] = None) -> None:
        self.cfg = cfg
        torch.set_num_threads(cfg.num_threads)
        self.device = resolve_device(cfg.device)
        self.out_dir = Path(cfg.out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        torch.manual_seed(cfg.seed)
        np.random.seed(cfg.seed)
        self.model = load_frozen_model(cfg.init, self.device)
        self.model.requires_grad_(False)
        self.model.decoder.requires_grad_(True)
        if cfg.train_part_codes:
            self.model.encoder.part.requires_grad_(True)
        # Eval mode everywhere: the decoder has no BatchNorm, and the part layer's BatchNorm
        # keeps its running statistics (what serving uses).
        self.model.eval()
        self._dataset = dataset
        self._extension: Optional[PoseDataset] = None
        self.trained = [p for p in self.model.parameters() if p.requires_grad]
        self.optimizer = torch.optim.AdamW(self.trained, lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.iteration = 0
        self.cache: list[CachedSample] = []
        self._stop = False
        self._validate = None

    @property
    def dataset(self) -> PoseDataset:
        if self._dataset is None:
            self._dataset = make_dataset(self.cfg.data)
        return self._dataset

    def dataset_for(self, i: int) -> PoseDataset:
        if self.cfg.data_extension is None or i < self.cfg.extension_from:
            return self.dataset
        if self._extension is None:
            self._extension = make_dataset(self.cfg.data_extension)
        return self._extension

    def _cache_key(self) -> dict[str, Any]:
        return {"cache_seed": self.cfg.cache_seed, "init": self.cfg.init, "data": self.cfg.data,
                "data_extension": self.cfg.data_extension,
                "extension_from": self.cfg.extension_from if self.cfg.data_extension else 0}

    @property
    def checkpoint_path(self) -> Path:
        return self.out_dir / "checkpoint.pt"

    def build_cache(self) -> None:
        """Loads out_dir/cache.pt when it has the configured samples, else computes it."""
        path = Path(self.cfg.cache) if self.cfg.cache else self.out_dir / "cache.pt"
        if path.exists():
            state = torch.load(path)
            key = self._cache_key()
            # Caches written before the data specs were stored are matched on seed and init.
            checked = key if "data" in state else {k: key[k] for k in ("cache_seed", "init")}
            if all(state[k] == v for k, v in checked.items()):
                # Sample i depends only on the key and i: a cache with more samples is cut,
                # one with fewer is extended.
                self.cache = [CachedSample(**c) for c in state["cache"][: self.cfg.samples]]
                print(f"loaded {len(self.cache)} cached samples from {path}", flush=True)
        if len(self.cache) == self.cfg.samples:
            return
        t0, first = time.perf_counter(), len(self.cache)
        for i in range(first, self.cfg.samples):
            ds = self.dataset_for(i)
            self.cache.append(cache_sample(self.model, ds, i % len(ds), self.cfg.cache_seed + i,
                                           self.device))
            if (i + 1) % 100 == 0 or i + 1 == self.cfg.samples:
                rate = (i + 1 - first) / (time.perf_counter() - t0)
                print(f"cached {i + 1}/{self.cfg.samples} ({rate:.3g}/s)", flush=True)
        state = {"samples": self.cfg.samples, **self._cache_key(),
                 "cache": [dataclasses.asdict(c) for c in self.cache]}
        torch.save(state, path.with_name(path.name + ".tmp"))
        path.with_name(path.name + ".tmp").replace(path)

    def lr_at(self, iteration: int) -> float:
        frac = min(iteration / max(self.cfg.iterations, 1), 1.0)
        low = self.cfg.lr * self.cfg.lr_final_fraction
        return low + 0.5 * (self.cfg.lr - low) * (1 + np.cos(np.pi * frac))

    def step(self, rng: np.random.Generator) -> dict[str, float]:
        train = self.cache[: len(self.cache) - self.cfg.holdout]
        chosen = rng.choice(len(train), size=min(self.cfg.batch_size, len(train)), replace=False)
        for g in self.optimizer.param_groups:
            g["lr"] = self.lr_at(self.iteration)
        losses = decoder_losses(self.model, [train[i] for i in chosen], self.cfg, self.device,
                                self.cfg.code_noise)
        self.optimizer.zero_grad(set_to_none=True)
        losses["total"].backward()
        if self.cfg.grad_clip_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.trained, self.cfg.grad_clip_norm)
        self.optimizer.step()
        self.iteration += 1
        return {k: float(v.detach()) for k, v in losses.items()}

    @torch.no_grad()
    def holdout_metrics(self) -> dict[str, float]:
        held = self.cache[len(self.cache) - self.cfg.holdout:]
        if not held:
            return {}
        sums: dict[str, float] = {}
        for lo in range(0, len(held), 32):
            part = held[lo:lo + 32]
            for k, v in decoder_losses(self.model, part, self.cfg, self.device).items():
                sums[k] = sums.get(k, 0.0) + float(v) * len(part)
        return {f"holdout_{k}": v / len(held) for k, v in sums.items()}

    def save_checkpoint(self, rng: np.random.Generator) -> None:
        state = {"decoder": self.model.decoder.state_dict(),
                 "part": self.model.encoder.part.state_dict(),
                 "optimizer": self.optimizer.state_dict(), "iteration": self.iteration,
                 "rng": rng.bit_generator.state, "config": dataclasses.asdict(self.cfg)}
        tmp = self.checkpoint_path.with_name("checkpoint.pt.tmp")
        torch.save(state, tmp)
        tmp.replace(self.checkpoint_path)

    def load_checkpoint(self, rng: np.random.Generator) -> None:
        state = torch.load(self.checkpoint_path, map_location=self.device)
        self.model.decoder.load_state_dict(state["decoder"])
        self.model.encoder.part.load_state_dict(state["part"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.iteration = int(state["iteration"])
        rng.bit_generator.state = state["rng"]

    def validate(self) -> None:
        if self.cfg.validation is None:
            return
        if self._validate is None:
            self._validate = make_validation(self.cfg.validation, self.dataset, self.device)
        metrics = self._validate(self.model, self.iteration)
        _append_csv(self.out_dir / "validation.csv", {"iteration": self.iteration, **metrics})
        print(f"validation it {self.iteration}: "
              + " ".join(f"{k} {v:.4g}" for k, v in metrics.items()), flush=True)

    def export(self, path: Optional[Path] = None) -> Path:
        path = path or self.out_dir / "model.safetensors"
        summary = {"data": self.dataset.summary(), "init": self.cfg.init,
                   "decoder_finetune": {k: v for k, v in dataclasses.asdict(self.cfg).items()
                                        if k not in ("data", "validation")}}
        last = getattr(self.model.decoder, f"lin{self.model.decoder.num_layers - 1}")
        saved = [last.weight.detach().clone(), last.bias.detach().clone()]
        with torch.no_grad():
            last.weight.mul_(self.cfg.export_residual_scale)
            last.bias.mul_(self.cfg.export_residual_scale)
        try:
            export.export_weights(self.model, path, summary)
        finally:
            with torch.no_grad():
                last.weight.copy_(saved[0])
                last.bias.copy_(saved[1])
        return path

    def run(self) -> None:
        cfg = self.cfg
        rng = np.random.default_rng(cfg.seed)
        if self.checkpoint_path.exists():
            self.load_checkpoint(rng)
            print(f"resumed at iteration {self.iteration}", flush=True)
        self.build_cache()
        if len(self.cache) <= cfg.holdout:
            raise ValueError(f"{len(self.cache)} cached samples, holdout {cfg.holdout}")
        previous = {s: signal.signal(s, lambda *_: setattr(self, "_stop", True))
                    for s in (signal.SIGTERM, signal.SIGINT)}
        t0, window = time.perf_counter(), []
        if self.iteration == 0:
            row = {"iteration": 0, **self.holdout_metrics()}
            _append_csv(self.out_dir / "holdout.csv", row)
            print("holdout it 0: " + " ".join(f"{k} {v:.4g}" for k, v in row.items()), flush=True)
        try:
            while self.iteration < cfg.iterations and not self._stop:
                window.append(self.step(rng))
                it = self.iteration
                if it % cfg.log_every == 0 or it == cfg.iterations:
                    mean = {k: float(np.mean([w[k] for w in window])) for k in window[0]}
                    window = []
                    rate = it / max(time.perf_counter() - t0, 1e-9)
                    _append_csv(self.out_dir / "log.csv",
                                {"iteration": it, "lr": self.lr_at(it), **mean})
                    print(f"it {it}/{cfg.iterations} lr {self.lr_at(it):.3g} "
                          + " ".join(f"{k} {v:.4g}" for k, v in mean.items())
                          + f" | {rate:.3g} it/s", flush=True)
                if it % cfg.checkpoint_every == 0 or it == cfg.iterations:
                    row = {"iteration": it, **self.holdout_metrics()}
                    _append_csv(self.out_dir / "holdout.csv", row)
                    print("holdout " + " ".join(f"{k} {v:.4g}" for k, v in row.items()),
                          flush=True)
                    self.save_checkpoint(rng)
                if cfg.validate_every and it % cfg.validate_every == 0:
                    self.validate()
        finally:
            self.save_checkpoint(rng)
            for s, handler in previous.items():
                signal.signal(s, handler)
        if self.iteration >= cfg.iterations:
            if not (cfg.validate_every and self.iteration % cfg.validate_every == 0):
                self.validate()
            print(f"exported {self.export()}", flush=True)


def load_config(path: str) -> FinetuneConfig:
    with open(path, encoding="utf-8") as f:
        return dataclass_from_dict(FinetuneConfig, json.load(f), f"fine-tune config {path}")


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", required=True, help="JSON FinetuneConfig")
    parser.add_argument("--out-dir", help="overrides out_dir")
    parser.add_argument("--iterations", type=int, help="overrides iterations")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=JSON",
                        help="overrides one config field (JSON value), e.g. --set lr=3e-3")
    parser.add_argument("--export-only", metavar="WEIGHTS",
                        help="do not train: export the run's checkpoint to WEIGHTS")
    args = parser.parse_args(argv)
    cfg = load_config(args.config)
    if args.out_dir:
        cfg.out_dir = args.out_dir
    if args.iterations is not None:
        cfg.iterations = args.iterations
    for item in args.set:
        key, _, value = item.partition("=")
        if key not in {f.name for f in dataclasses.fields(FinetuneConfig)}:
            raise SystemExit(f"--set: unknown field {key!r}")
        setattr(cfg, key, json.loads(value))
    tuner = DecoderFinetuner(cfg)
    if args.export_only:
        if not tuner.checkpoint_path.exists():
            print(f"no checkpoint at {tuner.checkpoint_path}", file=sys.stderr)
            return 1
        tuner.load_checkpoint(np.random.default_rng(cfg.seed))
        print(f"exported iteration {tuner.iteration} to {tuner.export(Path(args.export_only))}")
        return 0
    with open(tuner.out_dir / "config.json", "w", encoding="utf-8") as f:
        json.dump(dataclasses.asdict(cfg), f, indent=1)
    tuner.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
