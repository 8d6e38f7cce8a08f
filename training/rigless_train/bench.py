"""Timings of the training-side network: `python3 -m rigless_train.bench [--quick]`.

Prints one JSON object per line: trunk forward (eval) and forward+backward (train) at paper
and half widths on synthetic meshes of about 1k and 2.5k vertices, a whole training iteration
(batch 4, ~1k vertices) for the paper and small configurations, and the max-aggregation
variants. Best of --repeats runs, torch.set_num_threads(--threads).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Callable

import torch

from rigless_train.config import PAPER, SMALL, ModelConfig
from rigless_train.data_types import collate
from rigless_train.graph import GraphBatch
from rigless_train.losses import LossConfig, compute_losses
from rigless_train.model import PoseTransferModel, Trunk, max_over_incoming, max_over_incoming_reference
from rigless_train.synthetic import SyntheticDataset


def best_of(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def mesh_graph(resolution: float) -> GraphBatch:
    ds = SyntheticDataset(num_characters=3, resolution=resolution, spread_samples=0)
    return collate([ds.sample(0, 0)], "cpu").source.graph


def bench_trunk(cfg: ModelConfig, graph: GraphBatch, repeats: int) -> dict[str, float]:
    trunk = Trunk(cfg)

    def forward() -> None:
        trunk.eval()
        with torch.no_grad():
            trunk(graph)

    def forward_backward() -> None:
        trunk.train()
        trunk(graph).sum().backward()

    return {"forward_s": best_of(forward, repeats), "forward_backward_s": best_of(forward_backward, repeats)}


def bench_iteration(cfg: ModelConfig, repeats: int) -> float:
    torch.manual_seed(0)
    ds = SyntheticDataset(num_characters=8, resolution=1.0, spread_samples=256)
    batch = collate([ds.sample(i, 0) for i in range(4)], "cpu")
    model = PoseTransferModel(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)

    def step() -> None:
        losses = compute_losses(model, batch, LossConfig())
        opt.zero_grad()
        losses["total"].backward()
        opt.step()

    return best_of(step, repeats)


def bench_aggregation(graph: GraphBatch, width: int, repeats: int) -> dict[str, float]:
    receivers = graph.edge_index[1]
    messages = torch.randn(receivers.shape[0], width).relu_().requires_grad_()
    n = graph.num_vertices
    out = {}
    for name, fn in (
        ("segment_max", lambda m: max_over_incoming(m, receivers, graph.in_degree)),
        ("scatter_reduce_amax", lambda m: max_over_incoming_reference(m, receivers, n)),
    ):
        out[f"{name}_forward_backward_s"] = best_of(lambda: fn(messages).sum().backward(), repeats)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="skip the training iterations")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    for label, resolution in (("1k", 1.0), ("2.5k", 2.8)):
        graph = mesh_graph(resolution)
        info = {"vertices": graph.num_vertices, "edges": int(graph.edge_index.shape[1])}
        for cfg_name, cfg in (("paper", PAPER), ("half", SMALL)):
            print(json.dumps({"bench": "trunk", "mesh": label, "widths": cfg_name, **info,
                              **bench_trunk(cfg, graph, args.repeats)}), flush=True)  # fmt: skip
        print(json.dumps({"bench": "max_aggregation", "mesh": label, "width": 256, **info,
                          **bench_aggregation(graph, 256, args.repeats)}), flush=True)  # fmt: skip
    if not args.quick:
        for cfg_name, cfg in (("paper", PAPER), ("small", SMALL)):
            seconds = bench_iteration(cfg, max(1, args.repeats - 1))
            print(json.dumps({"bench": "train_iteration", "config": cfg_name, "batch": 4,
                              "iteration_s": seconds}), flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
