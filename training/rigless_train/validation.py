"""Validation on an evaluation manifest (docs/evaluation.md) for train.py.

Each case goes through what serving does: the C++ normalisation, proxy (at the model's
proxy_face_budget) and graph; the network runs on the proxies; the target's weights are
transferred back to its full mesh (C++ ProxyToOriginal) and LBS with the predicted part
transforms runs on the full target. MVE (mean vertex distance, % of target rest height) is
reported per group and overall, beside the analytic baseline (T^s applied, no decoder).
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from rigless_train import articulation as art
from rigless_train import native
from rigless_train.data import shared_dir
from rigless_train.data_types import Character, TrainingSample, collate
from rigless_train.model import PoseTransferModel


def _prepare(path: Path, budget: int) -> dict[str, Any]:
    n = native.load()
    vertices, faces = n.read_mesh(str(path))
    centre, scale = n.compute_normalization(vertices)
    proxy = n.build_proxy(vertices, faces, max_faces=budget)
    rest = torch.from_numpy(n.normalize(np.asarray(proxy.vertices), centre, scale))
    proxy_faces = np.asarray(proxy.faces)
    char = Character(
        name=path.stem, rest=rest, faces=torch.from_numpy(proxy_faces.astype(np.int64)),
        edge_index=torch.from_numpy(n.graph_edges(len(rest), proxy_faces)),
    )
    return {"char": char, "proxy": proxy, "centre": centre, "scale": scale,
            "full": torch.from_numpy(n.normalize(vertices, centre, scale))}


def manifest_validation(
    dataset: Any,
    device: torch.device,
    manifest: Optional[str] = None,
    every: int = 4,
    cases: Optional[list[str]] = None,
    proxy_face_budget: Optional[int] = None,
) -> Any:
    """A train.py ValidationFn over every `every`-th case of `manifest` (default
    <shared>/eval/dev/manifest.jsonl), or the case ids in `cases`. Metrics: mve, mve_analytic
    and per group mve/<group>, mve_analytic/<group> (×100 of the target rest height)."""
    del dataset  # validation reads the manifest, not the training data
    path = Path(manifest) if manifest else shared_dir() / "eval" / "dev" / "manifest.jsonl"
    with open(path, encoding="utf-8") as f:
        all_cases = [json.loads(line) for line in f if line.strip()]
    chosen = ([c for c in all_cases if c["id"] in set(cases)] if cases
              else all_cases[::max(1, every)])
    if not chosen:
        raise ValueError(f"validation: no cases selected from {path}")
    root = path.parent
    prepared: dict[tuple[str, int], dict[str, Any]] = {}

    def mesh(rel: str, budget: int) -> dict[str, Any]:
        key = (rel, budget)
        if key not in prepared:
            prepared[key] = _prepare(root / rel, budget)
        return prepared[key]

    @torch.no_grad()
    def validate(model: PoseTransferModel, iteration: int) -> dict[str, float]:
        del iteration
        n = native.load()
        budget = proxy_face_budget or model.cfg.proxy_face_budget
        errors: dict[str, list[float]] = defaultdict(list)
        analytic: dict[str, list[float]] = defaultdict(list)
        for case in chosen:
            src, tgt = mesh(case["source_rest"], budget), mesh(case["target_rest"], budget)
            posed_full, _ = n.read_mesh(str(root / case["source_posed"]))
            posed = n.normalize(posed_full[np.asarray(src["proxy"].to_original)],
                                src["centre"], src["scale"])
            gt_full, _ = n.read_mesh(str(root / case["target_posed"]))
            gt = torch.from_numpy(n.normalize(gt_full, tgt["centre"], tgt["scale"])).to(device)
            sample = TrainingSample(src["char"], torch.from_numpy(posed), tgt["char"],
                                    torch.zeros_like(tgt["char"].rest))
            b = collate([sample], device)
            s_enc = model.encode_rest(b.source.graph)
            t_enc = model.encode_rest(b.target.graph)
            result = model.transfer(s_enc, b.source_posed, t_enc)
            weights = torch.from_numpy(
                tgt["proxy"].transfer_to_original(t_enc.weights.cpu().numpy().astype(np.float32))
            ).to(device)
            full = tgt["full"].to(device)
            offsets = [0, int(full.shape[0])]
            analytic_applied = model.attach_absent(model.source_presence(s_enc), t_enc.centres,
                                                   result.source_transforms)
            for transforms, out in ((result.applied, errors), (analytic_applied, analytic)):
                rot, trans = art.transforms_to_rt(transforms)
                pred = art.linear_blend_skinning(full, weights, t_enc.centres, rot, trans, offsets)
                mve = 100.0 * float((pred - gt).norm(dim=1).mean())
                out[case["group"]].append(mve)
                out["all"].append(mve)
        metrics: dict[str, float] = {}
        for group in sorted(errors):
            suffix = "" if group == "all" else f"/{group}"
            metrics[f"mve{suffix}"] = float(np.mean(errors[group]))
            metrics[f"mve_analytic{suffix}"] = float(np.mean(analytic[group]))
        metrics["cases"] = float(len(chosen))
        return metrics

    return validate
