"""Driver of bench/run (see BENCHMARKS.md): runs rigless_frame_bench, bench/torch_bench.py
and `rigless_load` against a local rigless-server, then writes JSON, plots and BENCHMARKS.md.
Run through bench/run (it builds first); flags: --quick, --skip-grpc, --skip-torch, --wire-only
(only the frame codec's bytes and errors: procedural frames and the real clip, printed, nothing
written to BENCHMARKS.md), --prepare-only (only the prepare series: the source and 10k, 100k and
1M-vertex targets, stage by stage, median of several runs; printed and written to
out/bench/prepare.json, not to BENCHMARKS.md), --stream-output-only (only the vertex stream
against the transforms stream on 10k-1M-vertex targets; printed and written to
out/bench/stream_output.json)."""
from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

REPO = Path(__file__).resolve().parents[1]
BUILD = REPO / "build" / "release"
FRAME_BENCH = BUILD / "bench" / "rigless_frame_bench"
LOAD = BUILD / "bench" / "rigless_load"
SERVER = BUILD / "server" / "rigless-server"
SMALL = REPO / "models" / "default" / "model.safetensors"
OUT = REPO / "out" / "bench"
IMAGES = REPO / "bench" / "images"
PY = "/usr/bin/python3"


def loadavg() -> list[float]:
    return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]


def run_json_lines(cmd: list[str], timeout: int = 1800, env: dict | None = None) -> list[dict]:
    print("+", " ".join(f"{k}={v}" for k, v in (env or {}).items()), " ".join(str(c) for c in cmd),
          flush=True)
    before = loadavg()
    p = subprocess.run([str(c) for c in cmd], cwd=REPO, capture_output=True, text=True, timeout=timeout,
                       env={**os.environ, **(env or {})})
    if p.returncode != 0:
        raise SystemExit(f"failed ({p.returncode}): {cmd}\n{p.stderr[-3000:]}")
    after = loadavg()
    rows = []
    for line in p.stdout.splitlines():
        if line.startswith("{"):
            row = json.loads(line)
            row["loadavg_before"], row["loadavg_after"] = before, after
            rows.append(row)
    return rows


def machine() -> dict:
    cpu = Path("/proc/cpuinfo").read_text()
    model = re.search(r"model name\s*:\s*(.*)", cpu)
    flags = re.search(r"flags\s*:\s*(.*)", cpu)
    simd = [f for f in ("avx2", "fma", "avx512f") if flags and f in flags.group(1).split()]

    def version(cmd: list[str]) -> str:
        try:
            return subprocess.run(cmd, capture_output=True, text=True).stdout.splitlines()[0].strip()
        except Exception:  # noqa: BLE001
            return "?"

    torch_v = version([PY, "-c", "import torch; print(torch.__version__)"])
    mpl_v = version([PY, "-c", "import matplotlib; print(matplotlib.__version__)"])
    eigen = "?"
    sig = Path("/usr/include/eigen3/Eigen/src/Core/util/Macros.h")
    if sig.exists():
        t = sig.read_text()
        eigen = ".".join(re.search(rf"#define EIGEN_{k}_VERSION (\d+)", t).group(1)
                         for k in ("WORLD", "MAJOR", "MINOR"))
    return {
        "cpu": model.group(1) if model else platform.processor(),
        "simd": simd,
        "nproc": os.cpu_count(),
        "nproc_cmd": version(["nproc"]),
        "loadavg": loadavg(),
        "kernel": platform.release(),
        "compiler": version(["c++", "--version"]),
        "cmake": version(["cmake", "--version"]),
        "eigen": eigen,
        "python": version([PY, "--version"]),
        "torch": torch_v,
        "matplotlib": mpl_v,
        "git": version(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"]),
        "git_dirty": bool(subprocess.run(["git", "-C", str(REPO), "status", "--porcelain"],
                                         capture_output=True, text=True).stdout.strip()),
    }


@contextlib.contextmanager
def local_server() -> Iterator[str]:
    """A `rigless-server --threads 1` with the default model on 127.0.0.1; yields its address
    and stops it (SIGTERM) afterwards."""
    log = OUT / "server.log"
    with open(log, "w") as err:
        srv = subprocess.Popen([str(SERVER), "--listen=127.0.0.1:0", "--metrics-listen=",
                                f"--model={SMALL}", "--threads=1"], cwd=REPO, stderr=err)
    try:
        port = None
        for _ in range(300):
            for line in log.read_text().splitlines():
                if '"event":"serving"' in line:
                    port = json.loads(line)["port"]
            if port or srv.poll() is not None:
                break
            time.sleep(0.1)
        if not port:
            raise SystemExit(f"rigless-server did not start:\n{log.read_text()[-2000:]}")
        yield f"127.0.0.1:{port}"
    finally:
        srv.send_signal(signal.SIGTERM)
        try:
            srv.wait(timeout=30)
        except subprocess.TimeoutExpired:
            srv.kill()


def stream_output_rows(frames: int, runs: int) -> list[dict]:
    """One stream (window 1) of the BCN_Epileptic clip onto upright tori of 10k, 100k and 1M
    vertices, as vertices and as part transforms (the transforms stream, docs/service.md),
    `runs` times each after a warm-up that uploads and prepares the target: frames/s and
    latency as medians over the runs, bytes per frame down, skin bytes per stream."""
    rows = []
    with local_server() as addr:
        for vertices in (10000, 100000, 1000000):
            for output in ("vertices", "part-transforms"):
                base = [str(LOAD), "--server", addr, "--streams", "1", "--targets", "1",
                        "--target-vertices", str(vertices), "--output", output]
                subprocess.run(base + ["--rounds", "1", "--frames", "5"], cwd=REPO,
                               capture_output=True, timeout=900, check=True)
                before = loadavg()
                measured = []
                for k in range(runs):
                    out = OUT / f"stream-output-{vertices}-{output}-{k}.json"
                    subprocess.run(base + ["--rounds", "1", "--frames", str(frames), "--json", str(out)],
                                   cwd=REPO, capture_output=True, timeout=900, check=True)
                    measured.append(json.loads(out.read_text()))
                fps = sorted(m["frames_per_second"] for m in measured)
                p50 = sorted(m["latency_ms"]["p50"] for m in measured)
                row = dict(kind="stream_output", output=output, target_vertices=measured[0]["target_vertices"],
                           frames=frames, runs=runs, frames_per_second={"median": fps[runs // 2],
                                                                       "min": fps[0], "max": fps[-1]},
                           latency_p50_ms=p50[runs // 2], bytes_per_frame=measured[0]["bytes_per_frame"],
                           skin_bytes=measured[0]["skin_bytes_per_stream"], loadavg_before=before,
                           loadavg_after=loadavg(), server_threads=1)
                rows.append(row)
                print(f"  {row['target_vertices']:8d} vertices, {output:15}: {fps[runs // 2]:7.1f} frames/s "
                      f"[{fps[0]:.1f}-{fps[-1]:.1f}], {row['bytes_per_frame']:9.0f} bytes/frame, "
                      f"skin {row['skin_bytes']:.0f} bytes", flush=True)
    return rows


def grpc(streams_list: list[int], frames: int) -> list[dict]:
    with local_server() as addr:
        # Warm-up: uploads and prepares the targets (not reported).
        subprocess.run([str(LOAD), "--server", addr, "--streams", str(max(streams_list)),
                        "--rounds", "1", "--frames", "5", "--targets", "8"], cwd=REPO,
                       capture_output=True, timeout=600, check=True)
        rows = []
        for c in streams_list:
            out = OUT / f"load-c{c}.json"
            before = loadavg()
            subprocess.run([str(LOAD), "--server", addr, "--streams", str(c), "--rounds", "2",
                            "--frames", str(frames), "--targets", "8", "--window", "1",
                            "--json", str(out)], cwd=REPO, capture_output=True, timeout=900, check=True)
            row = json.loads(out.read_text())
            row.update(kind="grpc", loadavg_before=before, loadavg_after=loadavg(), server_threads=1)
            rows.append(row)
            print(f"  grpc {c} streams: {row['frames_per_second']:.1f} frames/s, "
                  f"p50 {row['latency_ms']['p50']:.1f} ms, p99 {row['latency_ms']['p99']:.1f} ms", flush=True)
        return rows


def profile(frames: str) -> dict:
    """perf record (no call graphs: the build keeps no frame pointers) of the per-frame loop at
    a 5k-face proxy; the top symbols by self time. Prepare (OpenMesh decimation) is in the
    same process, so its symbols appear too (about 15 % of the samples)."""
    data = OUT / "perf.data"
    cmd = ["perf", "record", "-q", "-o", str(data), str(FRAME_BENCH), "--weights", str(SMALL),
           "--source-faces", "5000", "--target-vertices", "10000", "--frames", frames]
    print("+", " ".join(cmd), flush=True)
    before = loadavg()
    p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    if p.returncode != 0:
        return {"kind": "profile", "error": p.stderr[-500:]}
    rep = subprocess.run(["perf", "report", "-i", str(data), "--sort", "symbol", "--stdio"],
                         capture_output=True, text=True).stdout
    top = []
    for line in rep.splitlines():
        m = re.match(r"\s+([0-9.]+)%\s+\[(.)\]\s+(.*\S)", line)
        if m:
            top.append({"percent": float(m.group(1)), "space": m.group(2), "symbol": m.group(3)[:160]})
    return {"kind": "profile", "command": " ".join(cmd[4:]), "top": top[:12],
            "loadavg_before": before, "loadavg_after": loadavg()}


X_MODELS = Path("/usr/share/assimp/models/X")
CLIP = "Epileptisch"


def wire_rows(frames: str) -> list[dict]:
    """The wire rows of rigless_frame_bench: the procedural bend (1.5k-face proxy, 10k-vertex
    torus) and, when assimp-testmodels is installed, the real clip BCN_Epileptic 'Epileptisch'
    retargeted onto Testwuson."""
    rows = []
    for r in run_json_lines([FRAME_BENCH, "--weights", SMALL, "--source-faces", "1500",
                             "--target-vertices", "10000", "--frames", frames, "--wire"]):
        if r["kind"] == "wire":
            r.update(model="small", series="wire")
            rows.append(r)
    if (X_MODELS / "BCN_Epileptic.X").exists():
        for r in run_json_lines([FRAME_BENCH, "--weights", SMALL, "--source-faces", "0",
                                 "--source-mesh", X_MODELS / "BCN_Epileptic.X", "--clip", CLIP,
                                 "--target-mesh", X_MODELS / "Testwuson.X", "--frames", frames,
                                 "--wire"]):
            if r["kind"] == "wire":
                r.update(model="small", series="wire_clip")
                rows.append(r)
    return rows


def prepare_rows(runs: int) -> list[dict]:
    """PrepareMesh of the source and of 10k, 100k and 1M-vertex targets at proxy budgets 1500
    (the small model's own) and 5000, `runs` times each: per stage median, min and max
    (PrepareTimings), small model, one thread."""
    rows = []
    for r in run_json_lines([FRAME_BENCH, "--weights", SMALL, "--source-faces", "1500,5000",
                             "--target-vertices", "10000,100000,1000000", "--prepare-only",
                             "--prepare-runs", str(runs)]):
        r.update(model="small", series="prepare")
        rows.append(r)
    return rows


def print_wire(rows: list[dict]) -> None:
    print(f"{'motion':12} {'direction':9} {'vertices':>8} {'coding':26} {'B/v/f mean':>10} "
          f"{'median':>7} {'err/height':>10} {'linear':>7} {'enc ms':>7} {'dec ms':>7}")
    for r in rows:
        print(f"{r['motion']:12} {r['direction']:9} {r['vertices']:8d} {r['coding']:26} "
              f"{r['mean_bytes_per_vertex']:10.2f} {r['delta_bytes_per_vertex']['median']:7.2f} "
              f"{r['max_error_over_height']:10.2e} {r['linear_frames']:3d}/{r['frames']:<3d} "
              f"{r['encode_ms']['median']:7.3f} {r['decode_ms']['median']:7.3f}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-build", action="store_true")
    ap.add_argument("--skip-grpc", action="store_true")
    ap.add_argument("--skip-torch", action="store_true")
    ap.add_argument("--wire-only", action="store_true")
    ap.add_argument("--prepare-only", action="store_true")
    ap.add_argument("--stream-output-only", action="store_true")
    a = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    if a.stream_output_only:
        res = {"machine": machine(), "started": datetime.datetime.utcnow().isoformat() + "Z",
               "quick": a.quick, "rows": stream_output_rows(20 if a.quick else 60, 3 if a.quick else 5)}
        res["finished"] = datetime.datetime.utcnow().isoformat() + "Z"
        (OUT / "stream_output.json").write_text(json.dumps(res, indent=1))
        sys.path.insert(0, str(REPO / "bench"))
        import report  # noqa: E402

        print("\n".join(report.stream_output_table(res)))
        return
    if a.prepare_only:
        res = {"machine": machine(), "started": datetime.datetime.utcnow().isoformat() + "Z",
               "quick": a.quick, "rows": prepare_rows(3 if a.quick else 5)}
        res["finished"] = datetime.datetime.utcnow().isoformat() + "Z"
        res["machine"]["loadavg_end"] = loadavg()
        (OUT / "prepare.json").write_text(json.dumps(res, indent=1))
        sys.path.insert(0, str(REPO / "bench"))
        import report  # noqa: E402

        print("\n".join(report.prepare_table(res)))
        return
    if a.wire_only:
        rows = wire_rows("5" if a.quick else "30")
        (OUT / "wire.json").write_text(json.dumps(rows, indent=1))
        print_wire(rows)
        return
    IMAGES.mkdir(parents=True, exist_ok=True)
    frames = "5" if a.quick else "15"
    res: dict = {"machine": machine(), "started": datetime.datetime.utcnow().isoformat() + "Z",
                 "quick": a.quick, "rows": []}
    rows = res["rows"]
    meshes = OUT / "meshes"
    paper = OUT / "paper.safetensors"
    if not paper.exists():
        subprocess.run([PY, REPO / "bench" / "torch_bench.py", "--paper-out", paper], check=True)
    fb = [FRAME_BENCH]
    for exe in ("rigless_gemm_peak", "rigless_gemm_peak_native"):
        for r in run_json_lines([BUILD / "bench" / exe]):
            r.update(build=exe)
            rows.append(r)
    if not a.skip_torch:
        rows.extend(run_json_lines([PY, REPO / "bench" / "torch_bench.py", "--gemm"]))
    for model, name in ((SMALL, "small"), (paper, "paper")):
        extra = ["--gemm", "--dump", meshes] if name == "small" else []
        for r in run_json_lines(fb + ["--weights", model, "--source-faces", "1500,5000",
                                      "--target-vertices", "10000,100000", "--frames", frames] + extra):
            r.update(model=name, series="main")
            rows.append(r)
    # The same main rows on the portable kernels (RIGLESS_SIMD=baseline, SSE2): the speed-up
    # of the run-time dispatched AVX2/AVX-512 copies, measured in the same run.
    for r in run_json_lines(fb + ["--weights", SMALL, "--source-faces", "1500,5000", "--target-vertices",
                                  "10000,100000", "--frames", frames, "--gemm"],
                            env={"RIGLESS_SIMD": "baseline"}):
        r.update(model="small", series="baseline_kernels")
        rows.append(r)
    src_sweep = "1000,2500,5000,10000" if a.quick else "1000,1500,2500,3500,5000,7500,10000"
    tgt_sweep = "1000,10000,100000" if a.quick else "1000,3000,10000,30000,100000,250000,500000"
    for r in run_json_lines(fb + ["--weights", SMALL, "--source-faces", src_sweep,
                                  "--target-vertices", "10000", "--frames", frames]):
        r.update(model="small", series="source_sweep")
        rows.append(r)
    for r in run_json_lines(fb + ["--weights", SMALL, "--source-faces", "1500",
                                  "--target-vertices", tgt_sweep, "--frames", frames]):
        r.update(model="small", series="target_sweep")
        rows.append(r)
    rows.extend(prepare_rows(3 if a.quick else 5))
    rows.extend(wire_rows("30"))
    x = X_MODELS
    if (x / "BCN_Epileptic.X").exists():
        for r in run_json_lines(fb + ["--weights", SMALL, "--source-faces", "0", "--source-mesh",
                                      x / "BCN_Epileptic.X", "--target-mesh", x / "Testwuson.X",
                                      "--frames", frames]):
            r.update(model="small", series="load_pair")
            rows.append(r)
    if not a.skip_torch:
        for model, name in ((SMALL, "small"), (paper, "paper")):
            for budget in (1500, 5000):
                for tv in (10000, 100000):
                    for r in run_json_lines([PY, REPO / "bench" / "torch_bench.py", "--weights", model,
                                             "--meshes", meshes, "--budget", str(budget),
                                             "--target-vertices", str(tv), "--frames", frames]):
                        r.update(model=name, series="main")
                        rows.append(r)
    if shutil.which("perf"):
        rows.append(profile(frames="60" if a.quick else "150"))
    if not a.skip_grpc:
        rows.extend(grpc([1, 2, 4, 8], 20 if a.quick else 60))
        rows.extend(stream_output_rows(20 if a.quick else 60, 3 if a.quick else 5))
    res["finished"] = datetime.datetime.utcnow().isoformat() + "Z"
    res["machine"]["loadavg_end"] = loadavg()
    stamp = datetime.datetime.utcnow().strftime("%Y%m%dT%H%M%SZ")
    path = OUT / f"bench-{stamp}.json"
    path.write_text(json.dumps(res, indent=1))
    (OUT / "latest.json").write_text(json.dumps(res, indent=1))
    print(f"wrote {path}")
    sys.path.insert(0, str(REPO / "bench"))
    import report  # noqa: E402

    print(report.render(res, REPO))


if __name__ == "__main__":
    main()
