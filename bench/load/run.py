#!/usr/bin/python3
"""Load benchmark: `rigless_load` at concurrency 1, 2, 4, 8 against (a) one replica directly
and (b) three replicas behind HAProxy (deploy/haproxy/haproxy.cfg), all on this machine.

    /usr/bin/python3 bench/load/run.py [--frames 60] [--rounds 2] [--targets 8] [--threads 1]
                                       [--concurrency 1,2,4,8] [--out out/load]

Every replica is a rigless-server on 127.0.0.1 with --model (default: the shipped default
model, what production serves) and --threads worker
threads (default 1, so "3 replicas" is 3 workers against 1). Each setup first runs one
warm-up load (uploads and prepares every target, not reported), then one run per
concurrency C: C workers, each `--rounds` streams of `--frames` frames, `--window 1` (one
frame in flight per stream: latency is one frame's round trip), over `--targets` targets.

Prints a markdown table (frames/s and per-frame latency p50/p90/p99 in ms per setup and
concurrency) and writes it with every run's `rigless_load --json` output, the machine
(cores, load average before/after) and the options to out/load/load-<UTC time>.json.
The processes are managed by tests/deploy/cluster.py (shared with the deploy tests).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "deploy"))
import cluster as cl  # noqa: E402


def run_setup(name: str, address: str, args, folder: Path, replicas) -> list[dict]:
    warm = cl.run_load(address, folder / f"{name}-warm-up.json", timeout=300,
                       streams=max(args.concurrency), rounds=args.rounds, frames=10,
                       targets=args.targets)
    if warm.returncode != 0:
        raise SystemExit(f"{name}: warm-up failed\n{warm.describe()}")
    rows = []
    for c in args.concurrency:
        before = {r.name: r.metric("rigless_frames_total") for r in replicas}
        result = cl.run_load(address, folder / f"{name}-c{c}.json", timeout=600, streams=c,
                             rounds=args.rounds, frames=args.frames, targets=args.targets,
                             window=1)
        if result.returncode != 0 or not result.summary:
            raise SystemExit(f"{name}, concurrency {c}: rigless_load failed\n{result.describe()}")
        frames = {r.name: r.metric("rigless_frames_total") - before[r.name] for r in replicas}
        print(f"  {name} c={c}: {result.output.splitlines()[0]}", file=sys.stderr)
        rows.append({"setup": name, "concurrency": c, "load": result.summary,
                     "frames_by_replica": frames})
    return rows


def markdown(rows: list[dict]) -> str:
    out = ["| setup | concurrency | frames/s | p50 ms | p90 ms | p99 ms | frames by replica |",
           "|---|---:|---:|---:|---:|---:|---|"]
    for row in rows:
        s = row["load"]
        lat = s["latency_ms"]
        by = ", ".join(f"{k} {v:.0f}" for k, v in sorted(row["frames_by_replica"].items()))
        out.append(f"| {row['setup']} | {row['concurrency']} | {s['frames_per_second']:.1f} | "
                   f"{lat['p50']:.1f} | {lat['p90']:.1f} | {lat['p99']:.1f} | {by} |")
    return "\n".join(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--targets", type=int, default=8)
    parser.add_argument("--threads", type=int, default=1, help="worker threads per replica")
    parser.add_argument("--concurrency", default="1,2,4,8")
    parser.add_argument("--out", type=Path, default=REPO / "out" / "load")
    parser.add_argument("--model", type=Path,
                        default=REPO / "models" / "default" / "model.safetensors")
    args = parser.parse_args()
    args.concurrency = [int(c) for c in args.concurrency.split(",")]
    problems = cl.missing_prerequisites(need_prometheus=False)
    if problems:
        print("cannot run: " + "; ".join(problems), file=sys.stderr)
        return 2

    cl.interrupt_on_sigterm()
    load_before = os.getloadavg()
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="rigless-bench-") as tmp:
        folder = Path(tmp)
        single = cl.start_replica(folder / "single", "single", threads=args.threads,
                                  model=args.model)
        try:
            rows += run_setup("1 replica, direct", single.address, args, folder, [single])
        finally:
            single.process.stop()
        cluster = cl.Cluster(folder / "cluster", replicas=3, prometheus=False, threads=args.threads,
                             model=args.model)
        try:
            rows += run_setup("3 replicas, HAProxy", cluster.address, args, folder,
                              cluster.replicas)
        finally:
            cluster.stop()
    load_after = os.getloadavg()

    table = markdown(rows)
    machine = (f"{os.cpu_count()} cores ({platform.processor() or platform.machine()}), load "
               f"average {load_before[0]:.2f} before, {load_after[0]:.2f} after")
    print(f"rigless_load: {args.rounds} rounds x {args.frames} frames per worker, "
          f"{args.targets} targets, window 1, {args.threads} worker thread(s) per replica; "
          f"{machine}\n")
    print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    path = args.out / f"load-{stamp}.json"
    path.write_text(json.dumps({
        "options": {"frames": args.frames, "rounds": args.rounds, "targets": args.targets,
                    "threads_per_replica": args.threads, "window": 1,
                    "concurrency": args.concurrency},
        "machine": {"cores": os.cpu_count(), "loadavg_before": load_before,
                    "loadavg_after": load_after, "platform": platform.platform()},
        "runs": rows,
        "markdown": table,
    }, indent=1) + "\n")
    print(f"\n(JSON: {path.relative_to(REPO) if path.is_relative_to(REPO) else path})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
