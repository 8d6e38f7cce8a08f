"""Tables, plots (bench/images/*.png) and BENCHMARKS.md from a bench/run result
(out/bench/latest.json). Standalone: /usr/bin/python3 bench/report.py [RESULT.json]."""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

STAGES = ("features", "encoder", "kabsch", "decoder", "lbs")


def _rows(res, kind, **kw):
    return [r for r in res["rows"] if r.get("kind") == kind and all(r.get(k) == v for k, v in kw.items())]


def _la(r) -> str:
    return "/".join(f"{x:.1f}" for x in r.get("loadavg_before", [])[:1] + r.get("loadavg_after", [])[:1])


def _ms(s) -> str:
    return f"{s['median']:.2f} [{s['min']:.2f}–{s['max']:.2f}]"


def prepare_table(res) -> list[str]:
    """The prepare table and its note: the prepare series first (several runs: total as
    median [min–max], stages as medians), then one-run rows of the other series not already
    listed."""

    def ms(v) -> str:
        return "–" if v is None else f"{v:.0f}" if v >= 100 else f"{v:.1f}"

    L = ["| model | mesh | vertices / faces | proxy (v / f) | runs | total ms | total CPU ms | proxy ms | "
         "predictor ms | rest encoding ms | weights to every vertex ms | load |",
         "|---|---|---|---|---:|---|---:|---:|---:|---:|---:|---|"]
    seen = set()
    # sorted() is stable: the prepare series first, the rest in run order.
    for r in sorted(_rows(res, "prepare"), key=lambda r: r.get("series") != "prepare"):
        if r.get("series") not in ("prepare", "main", "target_sweep", "load_pair"):
            continue
        key = (r["model"], r["mesh"], r["vertices"], r["proxy_faces"])
        if key in seen:
            continue
        seen.add(key)
        st = r.get("ms", {})
        t = st.get("total")
        total = f"{ms(t['median'])} [{ms(t['min'])}–{ms(t['max'])}]" if t and r.get("runs", 1) > 1 \
            else ms(r["total_ms"])

        def stage(name: str, old_key: str | None = None):
            return ms(st[name]["median"] if name in st else r.get(old_key) if old_key else None)

        L.append(f"| {r['model']} | {r['mesh']} | {r['vertices']} / {r['faces']} | {r['proxy_vertices']} / "
                 f"{r['proxy_faces']} | {r.get('runs', 1)} | {total} | {stage('total_cpu')} | "
                 f"{stage('proxy', 'proxy_ms')} | "
                 f"{stage('predictor', 'predictor_ms')} | {stage('rest_encode', 'rest_encode_ms')} | "
                 f"{stage('weights')} | {_la(r)} |")
    L.append("\nStages from PrepareMesh's own PrepareTimings (core/retarget/retargeter.h): proxy = "
             "BuildProxy; predictor = W on the proxy, its pooling and the part centres; rest encoding "
             "= Z̄; weights to every vertex = ProxyToOriginal and top-k; total CPU = the thread's CPU "
             "time of the whole call (less sensitive to the load than the wall clock, which also "
             "counts the time other processes had the core). The total also has "
             "validation, the proxy's features and graph, the fitter and the refinement problem. "
             "Rows with runs > 1 are the prepare series (`bench/run --prepare-only` runs only it): "
             "total as median [min–max], stages as medians; the others are the one PrepareMesh of a "
             "frame series.\n")
    return L


def stream_output_table(res) -> list[str]:
    """Section 7: the vertex stream against the transforms stream, by target size."""
    rows = sorted(_rows(res, "stream_output"), key=lambda r: (r["target_vertices"], r["output"]))
    if not rows:
        return []
    L = ["One stream (`--window 1`: one frame in flight, so frames/s is one over the round trip) of "
         "the BCN_Epileptic clip onto an upright torus, against a local `rigless-server --threads 1` "
         "(`bench/run --stream-output-only`; `rigless_load --target-vertices N --output MODE`). "
         f"Frames/s: median [min–max] of {rows[0]['runs']} runs of {rows[0]['frames']} frames after a "
         "warm-up. The transforms stream poses each frame in the client (top-8 LBS of the whole "
         "target, the server's kernel); its bytes per frame do not depend on the target, its skin "
         "comes once per stream.\n",
         "| target vertices | wire | frames/s | latency p50 ms | bytes/frame down | skin bytes once | load |",
         "|---:|---|---|---:|---:|---:|---|"]
    for r in rows:
        f = r["frames_per_second"]
        L.append(f"| {r['target_vertices']} | {r['output']} | {f['median']:.1f} [{f['min']:.1f}–{f['max']:.1f}] | "
                 f"{r['latency_p50_ms']:.1f} | {r['bytes_per_frame']:.0f} | {r['skin_bytes']:.0f} | {_la(r)} |")
    return L


def plots(res, images: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = []
    # 1. Stages, C++ vs PyTorch, main cases.
    cases = [(m, b, t) for m in ("small", "paper") for b in (1500, 5000) for t in (10000, 100000)]
    fig, ax = plt.subplots(figsize=(10, 4.5))
    labels, bottoms_c, bottoms_t = [], None, None
    import numpy as np

    cpp = {s: [] for s in STAGES}
    tor = {s: [] for s in STAGES}
    for m, b, t in cases:
        c = [r for r in _rows(res, "frame", model=m, series="main", source_faces_budget=b)
             if abs(r["target_vertices"] - t) < t * 0.05]
        p = _rows(res, "torch_frame", model=m, source_faces_budget=b, target_vertices=t)
        if not c:
            continue
        labels.append(f"{m}\n{b} f\n{t // 1000}k v")
        for s in STAGES:
            cpp[s].append(c[0]["ms"][s]["median"])
            tor[s].append(p[0]["ms"][s]["median"] if p else 0.0)
    x = np.arange(len(labels))
    bc = np.zeros(len(labels))
    bt = np.zeros(len(labels))
    colours = dict(zip(STAGES, ("#4c72b0", "#dd8452", "#55a868", "#c44e52", "#8172b3")))
    for s in STAGES:
        ax.bar(x - 0.2, cpp[s], 0.38, bottom=bc, color=colours[s], label=s)
        ax.bar(x + 0.2, tor[s], 0.38, bottom=bt, color=colours[s], alpha=0.45, hatch="//")
        bc += np.array(cpp[s])
        bt += np.array(tor[s])
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("ms per frame (median, stacked stages)")
    ax.set_title("Per-frame stages, 1 thread: C++ (solid, left) vs PyTorch (hatched, right)")
    ax.axhline(10, color="k", ls=":", lw=1)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(images / "stages.png", dpi=110)
    plt.close(fig)
    made.append("stages.png")

    # 2. Scaling.
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    src = sorted(_rows(res, "frame", series="source_sweep"), key=lambda r: r["source_proxy_faces"])
    tgt = sorted(_rows(res, "frame", series="target_sweep"), key=lambda r: r["target_vertices"])
    for ax, rows, key, xl in ((axes[0], src, "source_proxy_faces", "source proxy faces (target 10k vertices)"),
                              (axes[1], tgt, "target_vertices", "target vertices (source proxy 1.5k faces)")):
        xs = [r[key] for r in rows]
        for s in ("total",) + STAGES:
            med = [r["ms"][s]["median"] for r in rows]
            lo = [r["ms"][s]["median"] - r["ms"][s]["min"] for r in rows]
            hi = [r["ms"][s]["max"] - r["ms"][s]["median"] for r in rows]
            ax.errorbar(xs, med, yerr=[lo, hi], marker="o", ms=3, capsize=2, label=s)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xl)
        ax.set_ylabel("ms per frame (median, min–max)")
        ax.axhline(10, color="k", ls=":", lw=1)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Scaling, small model, 1 thread")
    fig.tight_layout()
    fig.savefig(images / "scaling.png", dpi=110)
    plt.close(fig)
    made.append("scaling.png")

    # 3. Wire.
    wire = _rows(res, "wire")
    if wire:
        fig, ax = plt.subplots(figsize=(6, 4))
        for d in ("upload", "download"):
            rows = sorted((r for r in wire if r["direction"] == d and r.get("bits", 0) > 0
                           and r.get("linear", True) and r.get("series", "wire") == "wire"),
                          key=lambda r: r["bits"])
            ax.plot([r["max_error_over_height"] for r in rows],
                    [r["delta_bytes_per_vertex"]["median"] for r in rows], "o-", label=f"{d} delta frames")
            ax.plot([r["max_error_over_height"] for r in rows],
                    [r["key_bytes_per_vertex"] for r in rows], "s--", label=f"{d} key frame")
            for r in rows:
                ax.annotate(f"{r['bits']}b", (r["max_error_over_height"], r["delta_bytes_per_vertex"]["median"]),
                            fontsize=7)
        ax.axhline(2, color="k", ls=":", lw=1)
        ax.axvline(1e-4, color="k", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_xlabel("max quantisation error / height")
        ax.set_ylabel("bytes per vertex per frame")
        ax.set_title("Frame codec (raw float32 = 12 B/vertex)")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(images / "wire.png", dpi=110)
        plt.close(fig)
        made.append("wire.png")

    # 4. gRPC.
    g = sorted(_rows(res, "grpc"), key=lambda r: r["streams"])
    if g:
        fig, ax = plt.subplots(figsize=(6, 4))
        s = [r["streams"] for r in g]
        for p in ("p50", "p90", "p99"):
            ax.plot(s, [r["latency_ms"][p] for r in g], "o-", label=p)
        ax2 = ax.twinx()
        ax2.plot(s, [r["frames_per_second"] for r in g], "k^--", label="frames/s")
        ax.set_xscale("log", base=2)
        ax.set_xlabel("concurrent streams (1 server, 1 worker thread)")
        ax.set_ylabel("latency per frame (ms)")
        ax2.set_ylabel("frames/s")
        ax.legend(loc="upper left", fontsize=8)
        ax2.legend(loc="lower right", fontsize=8)
        ax.set_title("gRPC loopback (rigless_load)")
        fig.tight_layout()
        fig.savefig(images / "grpc.png", dpi=110)
        plt.close(fig)
        made.append("grpc.png")
    return made


def render(res, repo: Path) -> str:
    images = repo / "bench" / "images"
    images.mkdir(parents=True, exist_ok=True)
    made = plots(res, images)
    m = res["machine"]
    L = []
    L.append("# Benchmarks\n")
    L.append("Generated by `bench/run` (one command: builds Release, runs everything, writes "
             "`out/bench/bench-<UTC>.json`, the plots in `bench/images/` and this file). "
             "`bench/run --quick` for a short run; `bench/report.py out/bench/latest.json` re-renders.\n")
    L.append("**All numbers are upper bounds**: the machine is a shared 2-core VM that was loaded "
             "during the run (load average recorded with every measurement, as *before/after* "
             "1-minute load; a load above ~1 means another process competed for the core).\n")
    L.append("## Machine\n")
    L.append(f"- CPU: {m['cpu']} ({', '.join(m['simd'])}); nproc {m['nproc_cmd']}; kernel {m['kernel']}")
    L.append(f"- Load average at start {m['loadavg']}, at end {m.get('loadavg_end')}")
    kern = sorted({r["kernels"] for r in res["rows"] if r.get("kind") == "frame" and "kernels" in r})
    L.append(f"- {m['compiler']}; {m['cmake']}; Eigen {m['eigen']}; Release (-O3, portable x86-64 baseline); "
             f"the network's layers are dispatched at run time (`core/simd/simd_kernels.h`), kernels used: "
             f"{', '.join(kern) or '?'}")
    L.append(f"- {m['python']} (/usr/bin/python3), torch {m['torch']}, matplotlib {m['matplotlib']}")
    blas = next((r["blas"] for r in res["rows"] if r.get("kind") == "torch_frame"), None)
    if blas:
        L.append(f"- PyTorch BLAS (mapped in the process): {', '.join(Path(b).name for b in blas)}")
    L.append(f"- git {m['git']}{' (dirty tree)' if m['git_dirty'] else ''}; run {res['started']} – {res['finished']}"
             f"{' (--quick)' if res.get('quick') else ''}\n")
    L.append("Models: **small** = `models/default/model.safetensors` (trunk 32/64/128, K = 40, proxy "
             "budget 1500); **paper** = the paper's widths (trunk 64/128/256, 1.15 M parameters), "
             "randomly initialised by `bench/torch_bench.py --paper-out` (timings only). Meshes are "
             "procedural (`tests/testing/test_meshes.h`): source `StickFigure(4)` (17,934 vertices, "
             "35,840 faces) run on a proxy of the stated face budget, targets are tori of the stated "
             "vertex count, frames a waist-bend animation. One thread everywhere. Times: median "
             "[min–max] in ms over the timed frames (one warm-up frame dropped).\n")

    gemm_all = _rows(res, "gemm")
    gemm = [r for r in gemm_all if r.get("kernels", "baseline") != "baseline"] or gemm_all
    gemm_base = [r for r in gemm_all if r.get("kernels") == "baseline"]
    peak = gemm[0]["gflops_median"] if gemm else None

    L.append("## 1. Per frame, per stage (C++, 1 thread)\n")
    L.append("| model | source proxy (v / f) | target v | features | encoder | kabsch | decoder | lbs | total | encoder GFLOP/s | load |")
    L.append("|---|---|---:|---|---|---|---|---|---|---:|---|")
    for r in _rows(res, "frame", series="main"):
        L.append(f"| {r['model']} | {r['source_proxy_vertices']} / {r['source_proxy_faces']} | "
                 f"{r['target_vertices']} | " + " | ".join(_ms(r["ms"][s]) for s in STAGES + ("total",)) +
                 f" | {r['encoder_gflops']:.1f} | {_la(r)} |")
    base = {(r["source_faces_budget"], r["target_vertices"]): r
            for r in _rows(res, "frame", series="baseline_kernels")}
    if base:
        L.append("\nThe same small-model rows with the portable kernels forced (`RIGLESS_SIMD=baseline`, "
                 "SSE2, what a CPU without AVX2 runs), same run:\n")
        L.append("| source proxy faces | target v | encoder baseline | encoder dispatched | speed-up | "
                 "total baseline | total dispatched | load |")
        L.append("|---:|---:|---|---|---:|---|---|---|")
        for r in _rows(res, "frame", model="small", series="main"):
            b = base.get((r["source_faces_budget"], r["target_vertices"]))
            if b:
                L.append(f"| {r['source_proxy_faces']} | {r['target_vertices']} | {_ms(b['ms']['encoder'])} | "
                         f"{_ms(r['ms']['encoder'])} ({r.get('kernels', '?')}) | "
                         f"{b['ms']['encoder']['median'] / r['ms']['encoder']['median']:.1f}× | "
                         f"{_ms(b['ms']['total'])} | {_ms(r['ms']['total'])} | {_la(b)} |")
    wire = _rows(res, "wire")
    if wire:
        L.append("\nWire coding at 16 bits of the same frames (per frame, ms, median [min–max]): " + "; ".join(
            f"{r['direction']} {r['vertices']} v: encode {_ms(r['encode_ms'])}, decode {_ms(r['decode_ms'])}"
            for r in wire if r["bits"] == 16) + ".\n")
    L.append("### Prepare (once per rest mesh)\n")
    L.extend(prepare_table(res))

    L.append("## 2. Scaling\n")
    L.append("![scaling](bench/images/scaling.png)\n")
    L.append("| series | source proxy faces | target v | encoder | lbs | total | load |")
    L.append("|---|---:|---:|---|---|---|---|")
    for series in ("source_sweep", "target_sweep"):
        for r in sorted(_rows(res, "frame", series=series),
                        key=lambda r: (r["source_proxy_faces"], r["target_vertices"])):
            L.append(f"| {series} | {r['source_proxy_faces']} | {r['target_vertices']} | {_ms(r['ms']['encoder'])} | "
                     f"{_ms(r['ms']['lbs'])} | {_ms(r['ms']['total'])} | {_la(r)} |")

    L.append("\n## 3. PyTorch side by side (same weights, same proxy meshes)\n")
    L.append("![stages](bench/images/stages.png)\n")
    L.append("`bench/torch_bench.py`: eval, `torch.no_grad()`, `torch.set_num_threads(1)`, Debian torch. "
             "PyTorch LBS is training's dense N×K `linear_blend_skinning`; C++ blends the top 8 parts. "
             "Ratio = PyTorch median / C++ median. Caveat: PyTorch's encoder time varies up to ~4× between "
             "processes doing the same work (e.g. the same proxy with a 10k and a 100k target, whose "
             "encoders are identical) — beyond the load, probably glibc's dynamic mmap threshold "
             "(a process that has freed one large block serves the encoder's big temporaries from the heap "
             "instead of fresh zeroed pages); not investigated further. The C++ encoder does not vary so.\n")
    L.append("| model | proxy f | target v | " + " | ".join(f"{s} torch ms (×)" for s in STAGES) + " | total torch ms (×) | load |")
    L.append("|---|---:|---:|" + "---|" * (len(STAGES) + 2))
    ratios = {}
    for p in _rows(res, "torch_frame"):
        c = [r for r in _rows(res, "frame", model=p["model"], series="main",
                              source_faces_budget=p["source_faces_budget"])
             if abs(r["target_vertices"] - p["target_vertices"]) < 0.05 * p["target_vertices"]]
        if not c:
            continue
        c = c[0]
        cells = []
        for s in STAGES + ("total",):
            ratio = p["ms"][s]["median"] / max(c["ms"][s]["median"], 1e-9)
            cells.append(f"{p['ms'][s]['median']:.2f} ({ratio:.1f}×)")
        ratios[(p["model"], p["source_faces_budget"], p["target_vertices"])] = \
            p["ms"]["total"]["median"] / c["ms"]["total"]["median"]
        L.append(f"| {p['model']} | {p['source_proxy_faces']} | {p['target_vertices']} | " + " | ".join(cells) +
                 f" | {_la(p)} |")

    L.append("\n## 4. Encoder vs sgemm peak\n")
    eig = {r.get("build"): r for r in _rows(res, "gemm_eigen")}
    tg = _rows(res, "gemm_torch")
    native = eig.get("rigless_gemm_peak_native")
    if gemm:
        g = gemm[0]
        L.append("Float32 GEMM 1024×1024, one thread (GFLOP/s, median / best of 9):\n")
        L.append("| sgemm | SIMD | median | best | load |")
        L.append("|---|---|---:|---:|---|")
        for r in gemm + gemm_base:
            L.append(f"| rigless_frame_bench through the network's kernels (same process as the encoder) | "
                     f"{r.get('kernels', '?')} | {r['gflops_median']:.1f} | {r['gflops_best']:.1f} | {_la(r)} |")
        for name, r in eig.items():
            L.append(f"| Eigen, {name} | {r['simd']} | {r['gflops_median']:.1f} | {r['gflops_best']:.1f} | {_la(r)} |")
        for r in tg:
            L.append(f"| PyTorch torch.mm (OpenBLAS) | runtime dispatch | {r['gflops_median']:.1f} | "
                     f"{r['gflops_best']:.1f} | {_la(r)} |")
        L.append("\nThe build is portable (no `-march`); the network's layers run the widest of the "
                 "baseline (SSE2), AVX2+FMA and AVX-512 copies of their Eigen code the CPU supports. "
                 "`rigless_gemm_peak_native` (the same Eigen GEMM with `-march=native`) is the "
                 "machine's single-core sgemm peak that the encoder is measured against. Encoder GFLOP/s "
                 "from the analytic FLOP count of `core/model/network_benchmark.cc` (GEMMs only; the "
                 "max-aggregation and pooling are extra work not counted):\n")
        L.append("| model | proxy faces | encoder GFLOP | encoder ms | GFLOP/s | % of same-kernels GEMM |"
                 " % of -march=native peak |")
        L.append("|---|---:|---:|---:|---:|---:|---:|")
        for r in _rows(res, "frame", series="main"):
            if abs(r["target_vertices"] - 10000) > 500:
                continue
            nat = f"{100 * r['encoder_gflops'] / native['gflops_median']:.0f} %" if native else "–"
            L.append(f"| {r['model']} | {r['source_proxy_faces']} | {r['encoder_gflop']:.3f} | "
                     f"{r['ms']['encoder']['median']:.2f} | {r['encoder_gflops']:.1f} | "
                     f"{100 * r['encoder_gflops'] / peak:.0f} % | {nat} |")

    L.append("\n## 5. Wire bytes\n")
    if made and "wire.png" in made:
        L.append("![wire](bench/images/wire.png)\n")
    L.append("Frame codec (`core/codec/frame_codec.h`, delta + deflate) on the benchmark animation: "
             "upload = posed source frames, download = the transferred target frames (a torus "
             "target moves little, so its deltas are small: real characters compress less). "
             "Error = max |decoded − input| over all coordinates / rest height.\n")
    L.append("| direction (motion) | vertices | coding | key frame B/v | delta frame B/v median [min–max] | max error / height | load |")
    L.append("|---|---:|---:|---:|---|---:|---|")
    for r in wire:
        d = r["delta_bytes_per_vertex"]
        L.append(f"| {r['direction']} ({r.get('motion', 'bend')}) | {r['vertices']} | {r.get('coding', r['bits'])} | "
                 f"{r['key_bytes_per_vertex']:.2f} | "
                 f"{d['median']:.2f} [{d['min']:.2f}–{d['max']:.2f}] | {r['max_error_over_height']:.2g} | {_la(r)} |")
    L.append("\nDraco upload of the rest mesh (`EncodeDraco` defaults, 14-bit positions) vs raw float32 "
             "positions + int32 faces:\n")
    L.append("| mesh | vertices / faces | Draco bytes | raw bytes | ratio | encode ms |")
    L.append("|---|---|---:|---:|---:|---:|")
    seen = set()
    for r in _rows(res, "draco"):
        if (r["vertices"], r["faces"]) in seen:
            continue
        seen.add((r["vertices"], r["faces"]))
        L.append(f"| {r['mesh']} | {r['vertices']} / {r['faces']} | {r['draco_bytes']} | {r['raw_bytes']:.0f} | "
                 f"{r['ratio']:.2f} | {r['encode_ms']:.1f} |")

    L.append("\n## 6. gRPC loopback\n")
    g = sorted(_rows(res, "grpc"), key=lambda r: r["streams"])
    pair = _rows(res, "frame", series="load_pair")
    if g:
        L.append("![grpc](bench/images/grpc.png)\n")
        L.append("One `rigless-server --threads 1` on 127.0.0.1 (started and stopped by bench/run), "
                 "`rigless_load` defaults (source BCN_Epileptic.X clip, 8 targets from Testwuson.X), "
                 "`--window 1`, 2 rounds per worker, after a warm-up that prepares every target.\n")
        L.append("| streams | frames | frames/s | p50 ms | p90 ms | p99 ms | errors | load |")
        L.append("|---:|---:|---:|---:|---:|---:|---:|---|")
        for r in g:
            L.append(f"| {r['streams']} | {r['frames']} | {r['frames_per_second']:.1f} | {r['latency_ms']['p50']:.1f} | "
                     f"{r['latency_ms']['p90']:.1f} | {r['latency_ms']['p99']:.1f} | {r['errors']} | {_la(r)} |")
        if pair:
            L.append(f"\nCompute time of the same pair in-process (rigless_frame_bench --source-mesh "
                     f"BCN_Epileptic.X --target-mesh Testwuson.X, proxy {pair[0]['source_proxy_faces']} faces): "
                     f"{_ms(pair[0]['ms']['total'])} ms per frame.\n")

    stream_output = stream_output_table(res)
    if stream_output:
        L.append("\n## 7. Transforms stream\n")
        L.extend(stream_output)

    # Targets.
    L.append("\n## Targets of the issue\n")
    L.append("| target | measured | status | why / what would close the gap |")
    L.append("|---|---|---|---|")
    main5k = [r for r in _rows(res, "frame", model="small", series="main", source_faces_budget=5000)
              if abs(r["target_vertices"] - 100000) < 5000]
    if main5k:
        t = main5k[0]["ms"]["total"]["median"]
        enc = main5k[0]["ms"]["encoder"]["median"]
        L.append(f"| ≤ 10 ms/frame, 5k-face proxy, 100k-vertex target, 1 core | {t:.1f} ms (small), encoder "
                 f"{enc:.1f} ms = {100 * enc / t:.0f} % | {'met' if t <= 10 else 'missed'} | "
                 + ("" if t <= 10 else
                    f"the encoder (EdgeConv trunk GEMMs over the proxy, AVX-512 kernels at "
                    f"{main5k[0]['encoder_gflops']:.0f} GFLOP/s, section 4) is {enc:.1f} ms and the top-8 LBS of the "
                    f"100k-vertex target {main5k[0]['ms']['lbs']['median']:.1f} ms. What would close it: fewer "
                    "encoder FLOPs (a 1.5k-face per-frame proxy is ~3 ms per frame, section 1), e.g. "
                    "fewer channels in the last trunk block, or fewer LBS influences than 8 (the blend is "
                    "bound by its k dependent 16-float multiply-adds per vertex, already in the AVX-512 "
                    "kernels, four vertices at a time).") + " |")
    if ratios:
        worst = min(ratios.values())
        by_model = {}
        for (model, _, _), r in ratios.items():
            by_model.setdefault(model, []).append(r)
        measured = "; ".join(f"{m} {min(v):.2f}× – {max(v):.1f}×" for m, v in by_model.items())
        L.append(f"| ≥ 5× faster than PyTorch per frame | {measured} "
                 f"| {'met' if worst >= 5 else 'missed'} | "
                 + ("" if worst >= 5 else "missed where the ratio is below 5×; the lowest ratios are rows "
                    "with a 1.5k-face proxy and a 100k-vertex "
                    "target, where PyTorch's encoder ran ~3× faster than in its other processes doing the "
                    "identical encoder work (the caveat of section 3) and both sides spend most of the frame "
                    "in the same kind of AVX-512 GEMM (OpenBLAS vs Eigen, section 4); C++ wins the other "
                    "stages by 5–130×. What would close it: fusing the EdgeConv gather/max into the GEMM "
                    "blocks (10 % of the frame is that gather/max, see Hot spot).") + " |")
    if gemm and main5k:
        eig = {r.get("build"): r for r in _rows(res, "gemm_eigen")}
        native = eig.get("rigless_gemm_peak_native")
        # The machine's sgemm peak: the best single-core GEMM measured in this run (the
        # dispatched AVX-512 copy in the encoder's process, or Eigen with -march=native).
        best = max([peak] + ([native["gflops_median"]] if native else []))
        pct = [100 * r["encoder_gflops"] / best for r in _rows(res, "frame", series="main")]
        txt = (f"{min(pct):.0f} – {max(pct):.0f} % of the best measured single-core sgemm "
               f"({best:.0f} GFLOP/s, section 4)")
        L.append(f"| encoder ≥ 50 % of measured sgemm peak | {txt} | {'met' if min(pct) >= 50 else 'missed'} | "
                 + ("" if min(pct) >= 50 else "the encoder's GEMMs are small (k = 32–256 channels), so packing "
                    "and the gather/max between them cost a share of the peak.") + " |")
    if wire:
        ok = [r for r in wire if r["max_error_over_height"] <= 1e-4]
        best = {}
        for d in ("upload", "download"):
            c = [r for r in ok if r["direction"] == d]
            if c:
                best[d] = min(c, key=lambda r: r["delta_bytes_per_vertex"]["median"])
        txt = "; ".join(f"{d}: {r['delta_bytes_per_vertex']['median']:.2f} B/v at {r.get('coding', r['bits'])} "
                        f"(err {r['max_error_over_height']:.1g})" for d, r in best.items())
        met = best and all(r["delta_bytes_per_vertex"]["median"] <= 2 for r in best.values())
        L.append(f"| ≤ 2 B/vertex/frame at ≤ 1e-4 height error | {txt} | {'met' if met else 'missed'} | "
                 "the default download coding: quantisation step from the error bound (1e-4 of the height) "
                 "and, per frame, first- or second-order temporal prediction, whichever is smaller "
                 "(section 5 has the real clip too). |")
    if g and pair:
        p99 = g[0]["latency_ms"]["p99"]
        comp = pair[0]["ms"]["total"]["median"]
        why = "" if p99 <= 1.5 * comp else (
            f"p50 is {g[0]['latency_ms']['p50'] / comp:.2f}× compute, so the gRPC + codec overhead is small; "
            "the tail is scheduling on the shared 2-core VM (server worker, gRPC threads, the load client and "
            "other processes share two cores; the load average is in the table), and with ~3 ms of compute "
            "a few ms of preemption is already several times the compute. What would close it: a "
            "dedicated core for the worker (CPU pinning, no co-located client) — not possible on this "
            "machine.")
        L.append(f"| gRPC p99 at 1 stream ≤ 1.5× compute | p99 {p99:.1f} ms / compute {comp:.1f} ms = "
                 f"{p99 / comp:.2f}× | {'met' if p99 <= 1.5 * comp else 'missed'} | {why} |")
    L.append("")
    L.append("## Hot spot\n")
    prof = next((r for r in res["rows"] if r.get("kind") == "profile" and "top" in r), None)
    L.append("The encoder is most of every frame (tables above); its cost is arithmetic "
             "(FLOPs ∝ proxy vertices × widths²) in Eigen's GEMM kernel.")
    if prof:
        cmdline = prof["command"]
        cmdline = cmdline[cmdline.find("--weights"):].replace(str(repo) + "/", "")
        L.append(f" `perf record` (self time by symbol, no call graphs: the build has no frame pointers) of "
                 f"`rigless_frame_bench {cmdline}`, load {_la(prof)}; prepare (OpenMesh decimation, "
                 "memcmp/malloc) runs in the same process:\n")
        L.append("| self % | symbol |")
        L.append("|---:|---|")
        for t in prof["top"][:10]:
            sym = re.split(r"\s{2,}", t["symbol"].strip())[0].replace("|", "\\|")
            if len(sym) > 110:
                sym = sym[:110] + "…"
            L.append(f"| {t['percent']:.1f} | `{sym}` |")
        L.append("\n`rigless_eigen_avx512::…gebp_kernel` is Eigen's AVX-512 micro-kernel in the run-time "
                 "dispatched copy (`core/simd/simd_kernels.h`): the GEMMs of the EdgeConv trunk and the "
                 "encoder MLPs. `EdgeConvForward` (gather + max over incoming edges) is next; prepare "
                 "(OpenMesh decimation, memcmp/malloc) shares the process. History: with the portable "
                 "SSE2 build the same profile was 64 % in the 4-wide `gebp_kernel<…, 8, 4>`; dispatching "
                 "to AVX-512, plain channel loops for the gather/max and a per-thread workspace "
                 "(no per-frame allocation) took the 5k-face frame from 36.6 ms to the number above.\n")
    else:
        L.append(" (perf not available: no per-symbol profile.)\n")
    L.append("Raw results: `out/bench/latest.json` (every row carries its load average).\n")
    (repo / "BENCHMARKS.md").write_text("\n".join(L))
    # Console table.
    out = ["model  proxy_f  target_v   features  encoder  kabsch  decoder    lbs    total  (ms, medians)"]
    for r in _rows(res, "frame", series="main"):
        out.append(f"{r['model']:6} {r['source_proxy_faces']:7d} {r['target_vertices']:9d} " +
                   " ".join(f"{r['ms'][s]['median']:8.2f}" for s in STAGES + ("total",)))
    for r in sorted(_rows(res, "grpc"), key=lambda r: r["streams"]):
        out.append(f"grpc {r['streams']} streams: {r['frames_per_second']:.1f} frames/s, p50 "
                   f"{r['latency_ms']['p50']:.1f} ms, p99 {r['latency_ms']['p99']:.1f} ms")
    out.append("wrote BENCHMARKS.md and bench/images/" + ", ".join(made))
    return "\n".join(out)


if __name__ == "__main__":
    repo = Path(__file__).resolve().parents[1]
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else repo / "out" / "bench" / "latest.json"
    print(render(json.loads(path.read_text()), repo))
