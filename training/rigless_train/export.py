"""Export and import of weights files and golden files (docs/weights-format.md)."""

from __future__ import annotations

import dataclasses

import hashlib
import json
import os
import subprocess
from pathlib import Path
from typing import Any

import torch

from rigless_train import tensor_names
from rigless_train.config import ModelConfig
from rigless_train.graph import collate_graphs, reference_one_ring_edges
from rigless_train.model import PoseTransferModel
from rigless_train.safetensors_io import SafetensorsError, read_safetensors, write_safetensors

FORMAT = "rigless-weights"
FORMAT_VERSION = "1"
ARCHITECTURE = "skeleton-free-pose-transfer"
NORMALISATION = "bbox-centre, y-height"
GOLDEN_FORMAT = "rigless-golden"


def git_revision() -> str:
    """`git describe --always --dirty` of the checkout holding this file, or "unknown"."""
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=40"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def weights_metadata(cfg: ModelConfig, training_summary: dict[str, Any]) -> dict[str, str]:
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "architecture": ARCHITECTURE,
        "model_config": cfg.to_json(),
        "normalisation": NORMALISATION,
        "proxy_face_budget": str(cfg.proxy_face_budget),
        "training_data": json.dumps(training_summary, sort_keys=True),
        "git_revision": git_revision(),
    }


def model_tensors(model: PoseTransferModel) -> dict[str, torch.Tensor]:
    """name → float32 CPU tensor for every name of tensor_names.expected_tensors, in order."""
    state = model.state_dict()
    out = {}
    for name, shape in tensor_names.expected_tensors(model.cfg).items():
        if name not in state:
            raise KeyError(f"model has no tensor {name!r} (tensor_names and model.py disagree)")
        tensor = state[name].detach().to("cpu", torch.float32).contiguous()
        if tuple(tensor.shape) != shape:
            raise ValueError(f"tensor {name!r} has shape {tuple(tensor.shape)}, expected {shape}")
        out[name] = tensor
    return out


def export_weights(
    model: PoseTransferModel, path: str | os.PathLike[str], training_summary: dict[str, Any]
) -> None:
    """Writes the model's weights (raw Linear and BatchNorm tensors) with full metadata."""
    write_safetensors(path, model_tensors(model), weights_metadata(model.cfg, training_summary))


def read_weights(path: str | os.PathLike[str]) -> tuple[ModelConfig, dict[str, torch.Tensor], dict[str, str]]:
    """Reads and validates a weights file: format, version, architecture, and exactly the
    expected tensor names with the expected shapes and dtype F32."""
    tensors, meta = read_safetensors(path)
    for key, want in (("format", FORMAT), ("format_version", FORMAT_VERSION),
                      ("architecture", ARCHITECTURE)):
        if meta.get(key) != want:
            raise SafetensorsError(f"{path}: metadata {key} is {meta.get(key)!r}, expected {want!r}")
    if "model_config" not in meta:
        raise SafetensorsError(f"{path}: metadata has no model_config")
    cfg = ModelConfig.from_json(meta["model_config"])
    expected = tensor_names.expected_tensors(cfg)
    missing = [n for n in expected if n not in tensors]
    unknown = [n for n in tensors if n not in expected]
    if missing or unknown:
        raise SafetensorsError(f"{path}: missing tensors {missing[:5]}, unknown tensors {unknown[:5]}"
                               f" ({len(missing)} missing, {len(unknown)} unknown)")
    for name, shape in expected.items():
        t = tensors[name]
        if tuple(t.shape) != shape or t.dtype != torch.float32:
            raise SafetensorsError(f"{path}: tensor {name!r} is {t.dtype} {tuple(t.shape)}, "
                                   f"expected float32 {shape}")
    return cfg, tensors, meta


def load_weights(model: PoseTransferModel, path: str | os.PathLike[str]) -> dict[str, str]:
    """Copies a weights file into `model` (same ModelConfig required); returns the metadata."""
    cfg, tensors, meta = read_weights(path)
    if cfg != model.cfg:
        raise ValueError(f"{path}: file was trained with {cfg}, model is {model.cfg}")
    state = model.state_dict()
    with torch.no_grad():
        for name, tensor in tensors.items():
            state[name].copy_(tensor.to(state[name].device))
    return meta


def with_config(model: PoseTransferModel, **fields: Any) -> PoseTransferModel:
    """`model` with inference-only ModelConfig fields changed (the part template, weight
    smoothing): tensors are shared, so a training stage can export the same weights with the
    choices made after it. Raises ValueError for a field that changes tensor shapes."""
    allowed = {"part_parents", "part_names", "weight_smoothing_steps"}
    if set(fields) - allowed:
        raise ValueError(f"with_config: only {sorted(allowed)} may change, not {sorted(set(fields) - allowed)}")
    cfg = dataclasses.replace(model.cfg, **fields)
    model.cfg = cfg
    model.predictor.smoothing_steps = cfg.weight_smoothing_steps
    return model


def load_model(path: str | os.PathLike[str], device: str | torch.device = "cpu") -> PoseTransferModel:
    """A new eval-mode model built from the ModelConfig stored in the file."""
    cfg, _, _ = read_weights(path)
    model = PoseTransferModel(cfg).to(device)
    load_weights(model, path)
    return model.eval()


@torch.no_grad()
def golden_tensors(
    model: PoseTransferModel,
    source_rest: torch.Tensor,
    source_faces: torch.Tensor,
    source_posed: torch.Tensor,
    target_rest: torch.Tensor,
    target_faces: torch.Tensor,
) -> dict[str, torch.Tensor]:
    """Inputs and every intermediate of one eval-mode transfer (names: tensor_names.GOLDEN_*).

    Vertices are in the normalised frame (graph.normalise_rest); faces int64 M×3."""
    was_training = model.training
    model.eval()
    device = next(model.parameters()).device
    s_edges = reference_one_ring_edges(source_faces, source_rest.shape[0])
    t_edges = reference_one_ring_edges(target_faces, target_rest.shape[0])
    dev = [x.to(device) for x in (source_rest, source_faces, source_posed, target_rest,
                                  target_faces, s_edges, t_edges)]
    sr, sf, sp, tr, tf, se, te = dev
    g_sr = collate_graphs([sr], [sf], [se])
    g_sp = collate_graphs([sp], [sf], [se])
    g_tr = collate_graphs([tr], [tf], [te])
    src = model.encode_rest(g_sr)
    tgt = model.encode_rest(g_tr)
    result = model.transfer(src, g_sp, tgt)
    model.train(was_training)
    out = {
        "input.source_rest.vertices": sr,
        "input.source_rest.faces": sf.to(torch.int32),
        "input.source_posed.vertices": sp,
        "input.target_rest.vertices": tr,
        "input.target_rest.faces": tf.to(torch.int32),
        "graph.source_rest.features": g_sr.x,
        "graph.source_posed.features": g_sp.x,
        "graph.target_rest.features": g_tr.x,
        "graph.source_rest.edge_index": se.to(torch.int32),
        "graph.target_rest.edge_index": te.to(torch.int32),
        "source_rest.predictor_trunk": model.predictor.trunk(g_sr),
        "source_rest.encoder_trunk": model.encoder.trunk(g_sr),
        "source.W": src.weights,
        "target.W": tgt.weights,
        "source.C": src.centres[0],
        "target.C": tgt.centres[0],
        "source_rest.Z": src.codes[0],
        "source_posed.Z": result.source_codes[0],
        "target_rest.Z": tgt.codes[0],
        "T_s": result.source_transforms[0],
        "decoder_out": result.decoder_out[0],
        "T_hat": result.transforms[0],
        "output.vertices": result.vertices,
    }
    expected = tensor_names.GOLDEN_INPUTS + tensor_names.GOLDEN_OUTPUTS
    assert tuple(out) == expected, "golden names drifted from tensor_names.GOLDEN_*"
    return {k: v.detach().cpu().contiguous() for k, v in out.items()}


def write_golden(
    model: PoseTransferModel,
    weights_path: str | os.PathLike[str],
    path: str | os.PathLike[str],
    source_rest: torch.Tensor,
    source_faces: torch.Tensor,
    source_posed: torch.Tensor,
    target_rest: torch.Tensor,
    target_faces: torch.Tensor,
    description: str = "",
) -> None:
    """Writes a golden file for C++ parity tests, bound to a weights file by its SHA-256."""
    tensors = golden_tensors(model, source_rest, source_faces, source_posed, target_rest,
                             target_faces)
    meta = {
        "format": GOLDEN_FORMAT,
        "format_version": FORMAT_VERSION,
        "weights_sha256": hashlib.sha256(Path(weights_path).read_bytes()).hexdigest(),
        "model_config": model.cfg.to_json(),
        "description": description,
        "git_revision": git_revision(),
    }
    write_safetensors(path, tensors, meta)
