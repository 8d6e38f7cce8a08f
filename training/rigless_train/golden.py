"""Golden files and test models for the C++ parity tests (docs/weights-format.md).

    /usr/bin/python3 -m rigless_train.golden --weights W --source-rest A.obj \
        --source-posed B.obj --target-rest C.obj --out G.safetensors
    /usr/bin/python3 -m rigless_train.golden make-model --preset tiny --seed 1 --out W
    /usr/bin/python3 -m rigless_train.golden synthetic-meshes --out-dir D
    /usr/bin/python3 -m rigless_train.golden bench --weights W --mesh A.obj [--repeats 7]

The golden command reads real OBJ meshes, normalises each rest mesh (bbox centre, Y height;
the posed source uses its rest's), runs the PyTorch model in eval mode and writes the inputs,
the exact features and edge lists used, and every intermediate (export.golden_tensors).
Metadata adds `inputs`: the JSON paths of the three OBJ files, so a C++ test can check that
its own preprocessing reproduces the golden inputs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

from rigless_train import export
from rigless_train.config import PRESETS, ModelConfig
from rigless_train.graph import collate_graphs, normalise_rest, reference_one_ring_edges
from rigless_train.model import PoseTransferModel
from rigless_train.safetensors_io import write_safetensors
from rigless_train.synthetic import SyntheticDataset



def read_obj(path: str | Path) -> tuple[torch.Tensor, torch.Tensor]:
    """(vertices N×3 float32, faces M×3 int64) of an OBJ's `v` and `f` lines, in file order;
    polygons are fan-triangulated, `f a/b/c` and negative indices are understood."""
    vertices: list[list[float]] = []
    faces: list[list[int]] = []
    for line in Path(path).read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            vertices.append([float(x) for x in parts[1:4]])
        elif parts[0] == "f":
            idx = [int(p.split("/")[0]) for p in parts[1:]]
            idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]
            faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    if not vertices or not faces:
        raise ValueError(f"{path}: no vertices or no faces")
    return torch.tensor(vertices, dtype=torch.float32), torch.tensor(faces, dtype=torch.int64)


def write_obj(path: str | Path, vertices: torch.Tensor, faces: torch.Tensor) -> None:
    """OBJ with 9 significant digits (float32 round-trips exactly)."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices.tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces.tolist()]
    Path(path).write_text("\n".join(lines) + "\n")


def make_model(cfg: ModelConfig, seed: int) -> PoseTransferModel:
    """A randomly initialised eval-mode model whose every tensor matters for parity:
    BatchNorm running statistics and affines are randomised (so folding is exercised, with
    some negative γ), the residual decoder's last layer is non-zero, and the skinning logits
    are scaled up so that argmax part labels are not decided by rounding noise."""
    torch.manual_seed(seed)
    model = PoseTransferModel(cfg)
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, torch.nn.BatchNorm1d):
                c = module.num_features
                module.running_mean.uniform_(0.0, 0.5)
                module.running_var.uniform_(0.5, 2.0)
                module.weight.copy_(torch.empty(c).uniform_(0.5, 1.5)
                                    * torch.where(torch.rand(c) < 0.2, -1.0, 1.0))
                module.bias.normal_(0.0, 0.1)
        last = getattr(model.decoder, f"lin{model.decoder.num_layers - 1}")
        last.weight.normal_(0.0, 0.05)
        last.bias.normal_(0.0, 0.02)
        model.predictor.out.weight.mul_(8.0)
    return model.eval()


def export_model(cfg: ModelConfig, seed: int, out: str | Path, preset: str) -> None:
    model = make_model(cfg, seed)
    export.export_weights(model, out, {"source": "random initialisation (rigless_train.golden)",
                                       "preset": preset, "seed": seed, "iterations": 0})


def write_golden_file(weights: str | Path, source_rest: str | Path, source_posed: str | Path,
                      target_rest: str | Path, out: str | Path,
                      model: PoseTransferModel | None = None) -> None:
    """Golden file for one mesh triple (OBJ paths, asset units)."""
    model = model if model is not None else export.load_model(weights)
    sr, sf = read_obj(source_rest)
    sp, spf = read_obj(source_posed)
    tr, tf = read_obj(target_rest)
    if sp.shape != sr.shape or not torch.equal(spf, sf):
        raise ValueError(f"{source_posed}: not a frame of {source_rest} (vertex count or faces differ)")
    sr_n, centre, scale = normalise_rest(sr)
    sp_n = (sp - centre) / scale
    tr_n, _, _ = normalise_rest(tr)
    tensors = export.golden_tensors(model, sr_n, sf, sp_n, tr_n, tf)
    inputs = {"source_rest": str(source_rest), "source_posed": str(source_posed),
              "target_rest": str(target_rest)}
    meta = {
        "format": export.GOLDEN_FORMAT,
        "format_version": export.FORMAT_VERSION,
        "weights_sha256": hashlib.sha256(Path(weights).read_bytes()).hexdigest(),
        "model_config": model.cfg.to_json(),
        "description": f"{Path(source_rest).name} posed as {Path(source_posed).name} -> "
                       f"{Path(target_rest).name}",
        "git_revision": export.git_revision(),
        "inputs": json.dumps(inputs, sort_keys=True),
    }
    write_safetensors(out, tensors, meta)


def synthetic_meshes(out_dir: str | Path, seed: int = 0) -> dict[str, str]:
    """Writes a synthetic source rest/posed and target rest (OBJ, asset units)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ds = SyntheticDataset(num_characters=3, resolution=0.6, spread_samples=0, seed=seed)
    rig_s, char_s, centre_s, scale_s = ds.character(0)
    rig_t, char_t, _, _ = ds.character(1)
    pose = ds.random_pose(np.random.default_rng(seed))
    posed = ds.posed(0, pose) * scale_s + torch.tensor(centre_s)
    paths = {"source_rest": out_dir / "synthetic_source.obj",
             "source_posed": out_dir / "synthetic_source_posed.obj",
             "target_rest": out_dir / "synthetic_target.obj"}
    write_obj(paths["source_rest"], torch.tensor(rig_s.vertices, dtype=torch.float32), char_s.faces)
    write_obj(paths["source_posed"], posed.float(), char_s.faces)
    write_obj(paths["target_rest"], torch.tensor(rig_t.vertices, dtype=torch.float32), char_t.faces)
    return {k: str(v) for k, v in paths.items()}


@torch.no_grad()
def bench(weights: str | Path, mesh: str | Path, repeats: int) -> dict[str, float]:
    """Median seconds of predictor, encoder and decoder (eval, one thread) on one mesh."""
    torch.set_num_threads(1)
    model = export.load_model(weights)
    v, f = read_obj(mesh)
    v, _, _ = normalise_rest(v)
    g = collate_graphs([v], [f], [reference_one_ring_edges(f, v.shape[0])])
    rest = model.encode_rest(g)
    k, p = model.cfg.num_parts, model.cfg.part_code_width
    z = torch.randn(1, k, p)
    t_s = torch.cat([torch.zeros(1, k, 3), torch.tensor([1.0, 0, 0, 0]).expand(1, k, 4)], -1)
    stages = {
        "predictor": lambda: model.predictor(g),
        "encoder": lambda: model.encoder(g, rest.h),
        "decoder": lambda: model.decode(z, z, z, t_s),
    }
    out: dict[str, float] = {"vertices": int(v.shape[0]), "edges": int(g.edge_index.shape[1])}
    for name, fn in stages.items():
        fn()
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        out[f"{name}_s"] = statistics.median(times)
    return out


def main(argv: list[str]) -> int:
    command = argv[0] if argv and argv[0] in ("make-model", "synthetic-meshes", "bench") else "golden"
    args_in = argv[1:] if command != "golden" else argv
    parser = argparse.ArgumentParser(prog=f"rigless_train.golden {command}")
    if command == "make-model":
        parser.add_argument("--preset", choices=sorted(PRESETS), required=True)
        parser.add_argument("--seed", type=int, default=0)
        parser.add_argument("--out", required=True)
        a = parser.parse_args(args_in)
        export_model(PRESETS[a.preset], a.seed, a.out, a.preset)
    elif command == "synthetic-meshes":
        parser.add_argument("--out-dir", required=True)
        parser.add_argument("--seed", type=int, default=0)
        a = parser.parse_args(args_in)
        print(json.dumps(synthetic_meshes(a.out_dir, a.seed)))
    elif command == "bench":
        parser.add_argument("--weights", required=True)
        parser.add_argument("--mesh", required=True)
        parser.add_argument("--repeats", type=int, default=7)
        a = parser.parse_args(args_in)
        print(json.dumps(bench(a.weights, a.mesh, a.repeats)))
    else:
        parser.add_argument("--weights", required=True)
        parser.add_argument("--source-rest", required=True)
        parser.add_argument("--source-posed", required=True)
        parser.add_argument("--target-rest", required=True)
        parser.add_argument("--out", required=True)
        a = parser.parse_args(args_in)
        write_golden_file(a.weights, a.source_rest, a.source_posed, a.target_rest, a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
