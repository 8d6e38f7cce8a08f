"""PyTorch side of bench/run: the same per-frame stages as rigless_frame_bench, eval + no_grad.

    /usr/bin/python3 bench/torch_bench.py --weights W --meshes DIR --budget 1500 \
        --target-vertices 10000 [--frames 15] [--threads 1] [--paper-out FILE]

Reads the source proxy (rest + posed) and target proxy OBJ files rigless_frame_bench --dump
wrote, builds the graphs like training does (rigless_train.graph), and times per frame:
features (collate_graphs of the posed proxy: normals + features), encoder (Zˢ), kabsch
(analytic Tˢ), decoder (T̂) and lbs (dense N_target×K LBS, as training's apply_transforms;
the C++ side blends only the top 8 parts). Prints one JSON line. --paper-out FILE writes a
randomly initialised paper-width weights file instead (for the C++ side) and exits.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "training"))

import torch  # noqa: E402

from rigless_train import articulation as art  # noqa: E402
from rigless_train.graph import collate_graphs, reference_one_ring_edges  # noqa: E402


def read_obj(path: str) -> tuple[torch.Tensor, torch.Tensor]:
    verts, faces = [], []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                faces.append([int(x.split("/")[0]) - 1 for x in line.split()[1:4]])
    return torch.tensor(verts, dtype=torch.float32), torch.tensor(faces, dtype=torch.int64)


def normalise(v: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    lo, hi = ref.min(0).values, ref.max(0).values
    return (v - (lo + hi) / 2) / (hi[1] - lo[1])


def stats(times: list[float]) -> dict[str, float]:
    t = sorted(x * 1e3 for x in times)
    q = statistics.quantiles(t, n=4) if len(t) > 1 else [t[0]] * 3
    return {"median": statistics.median(t), "min": t[0], "max": t[-1], "q1": q[0], "q3": q[2]}


def blas_libraries() -> list[str]:
    libs = set()
    with open("/proc/self/maps") as f:
        for line in f:
            if "blas" in line or "lapack" in line:
                libs.add(line.split()[-1])
    return sorted(libs)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--weights")
    p.add_argument("--meshes")
    p.add_argument("--budget", type=int, default=1500)
    p.add_argument("--target-vertices", type=int, default=10000)
    p.add_argument("--frames", type=int, default=15)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--paper-out")
    p.add_argument("--gemm", action="store_true", help="time a 1024² float32 torch.mm and exit")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    if a.gemm:
        x, y = torch.rand(1024, 1024), torch.rand(1024, 1024)
        x @ y
        times = []
        for _ in range(9):
            t0 = time.perf_counter()
            x @ y
            times.append(time.perf_counter() - t0)
        times.sort()
        gf = 2 * 1024 ** 3 * 1e-9
        print(json.dumps({"kind": "gemm_torch", "n": 1024, "threads": a.threads, "blas": blas_libraries(),
                          "gflops_median": gf / times[4], "gflops_best": gf / times[0]}))
        return
    if a.paper_out:
        from rigless_train.config import PAPER
        from rigless_train.export import export_weights
        from rigless_train.model import PoseTransferModel

        export_weights(PoseTransferModel(PAPER).eval(), a.paper_out,
                       {"note": "random initialisation, for benchmarks only"})
        return
    from rigless_train.export import load_model

    model = load_model(a.weights)
    stem = os.path.join(a.meshes, f"source_proxy_{a.budget}")
    sr, sf = read_obj(stem + "_rest.obj")
    sp, _ = read_obj(stem + "_posed.obj")
    tr, tf = read_obj(os.path.join(a.meshes, f"target_proxy_{a.budget}.obj"))
    sp, sr, tr = normalise(sp, sr), normalise(sr, sr), normalise(tr, tr)
    se = reference_one_ring_edges(sf, sr.shape[0])
    te = reference_one_ring_edges(tf, tr.shape[0])
    k = model.cfg.num_parts
    stages: dict[str, list[float]] = {s: [] for s in ("features", "encoder", "kabsch", "decoder", "lbs", "total")}
    with torch.no_grad():
        src = model.encode_rest(collate_graphs([sr], [sf], [se]))
        tgt = model.encode_rest(collate_graphs([tr], [tf], [te]))
        # Dense weights on a target of the requested size (LBS cost depends only on N×K).
        n = a.target_vertices
        t_rest = torch.rand(n, 3)
        t_w = torch.softmax(torch.randn(n, k), dim=1)
        for f in range(a.frames + 1):
            t0 = time.perf_counter()
            g = collate_graphs([sp], [sf], [se])
            t1 = time.perf_counter()
            z = model.encoder(g, src.h)
            t2 = time.perf_counter()
            t_s, _ = art.analytic_transforms(src.vertices, g.positions, src.h, src.labels,
                                             src.graph.batch, src.graph.offsets)
            t3 = time.perf_counter()
            _, t_hat = model.decode(z, src.codes, tgt.codes, t_s)
            t4 = time.perf_counter()
            rot, trans = art.transforms_to_rt(t_hat)
            art.linear_blend_skinning(t_rest, t_w, tgt.centres, rot, trans, [0, n])
            t5 = time.perf_counter()
            if f == 0:
                continue
            for name, dt in zip(stages, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t5 - t0)):
                stages[name].append(dt)
    print(json.dumps({
        "kind": "torch_frame", "source_faces_budget": a.budget, "source_proxy_vertices": sr.shape[0],
        "source_proxy_faces": sf.shape[0], "target_vertices": n, "frames": a.frames,
        "threads": a.threads, "torch": torch.__version__, "blas": blas_libraries(),
        "ms": {name: stats(v) for name, v in stages.items()},
    }))


if __name__ == "__main__":
    main()
