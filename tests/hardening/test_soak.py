"""Soak: many distinct targets through a small cache; the server's memory stays bounded.

One rigless-server (tiny model, 2 worker threads) with a small cache
(--cache-prepared-mib PREPARED_MIB, --cache-upload-mib UPLOAD_MIB). Two client threads keep
uploading new targets (tubes of ~2,000 vertices, each its own mesh id) and streaming
FRAMES frames onto each, for RIGLESS_SOAK_SECONDS (default 150, the CI value; 20-30 s is
enough to try it). A sampler reads VmRSS from /proc every 0.1 s.

Asserted:
  * peak VmRSS ≤ baseline + cache budget (prepared + upload) + OVERHEAD_MIB, where the
    baseline is VmRSS once the model is loaded and one warm-up stream ran (threads,
    gRPC and allocator arenas exist) and OVERHEAD_MIB allows for what the cache does not
    count (allocator fragmentation and retained arenas, gRPC buffers, per-stream state);
  * the cache evicted (rigless_cache_evictions_total > 0) and ends within its budget
    (rigless_cache_bytes ≤ budget once no stream pins anything);
  * no leak trend: the peak of the second half of the run is within LEAK_MIB of the first
    half's;
  * every frame of every stream was answered, in order.
The figures are printed (pytest -s) and, with RIGLESS_SOAK_REPORT=path, written as JSON.
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Iterator

import numpy as np
import pytest

import cluster as cl
import test_wire_protocol as wp
from hardening import vm_rss_bytes, wire_conftest
from pytest_support import drains  # tests/testing, put on sys.path by hardening.py

SOAK_SECONDS = float(os.environ.get("RIGLESS_SOAK_SECONDS", "150"))
PREPARED_MIB, UPLOAD_MIB = 8, 2
OVERHEAD_MIB = 64
LEAK_MIB = 24
FRAMES = 6
CLIENTS = 2
MIB = 1 << 20


@pytest.fixture()
def server(server_binary: Path, tmp_path: Path) -> Iterator[Any]:
    process = wire_conftest.start_server(server_binary, tmp_path, {
        "cache-prepared-mib": PREPARED_MIB,
        "cache-upload-mib": UPLOAD_MIB,
        "threads": 2,
        "replica": "soak",
    })
    with drains(process):
        yield process


def metrics(server: Any) -> dict:
    return cl.parse_metrics(cl.http_get(f"http://127.0.0.1:{server.serving['metrics_port']}/metrics"))


def target_mesh(i: int) -> wp.Mesh:
    """Target i: a ~2,000-vertex tube, its shape (and so its mesh id) different for every i."""
    return wp.tube(radius=0.2 + 0.0001 * (i % 1000), height=1.6 + 0.0001 * (i // 1000),
                   segments=40, rings=50, bulge=0.1 + 0.05 * np.sin(i))


class Sampler(threading.Thread):
    def __init__(self, pid: int):
        super().__init__(daemon=True)
        self.pid, self.samples, self.stop_event = pid, [], threading.Event()

    def run(self) -> None:
        while not self.stop_event.is_set():
            rss = vm_rss_bytes(self.pid)
            if rss:
                self.samples.append((time.monotonic(), rss))
            self.stop_event.wait(0.1)


def test_memory_stays_within_cache_budget_plus_overhead(server: Any, protos: SimpleNamespace) -> None:
    pb = protos.pb
    channel = server.connect()
    stub = protos.grpc.RetargetStub(channel)
    source_data = wp.draco_bytes(wp.SOURCE)
    wp.upload(stub, pb, source_data, "soak source")
    source_id = wp.mesh_id_of(source_data)
    frames = [wp.raw_frame(wp.bend_upper_half(wp.SOURCE.vertices, d))
              for d in np.linspace(0, 40, FRAMES)]
    counter = iter(range(1 << 30))
    counter_lock = threading.Lock()

    def one_target() -> int:
        with counter_lock:
            i = next(counter)
        data = wp.draco_bytes(target_mesh(i))
        target_id = wp.mesh_id_of(data)
        requests = wp.upload_requests(pb, data, target_id, f"soak target {i}", chunk_bytes=64 << 10)
        stub.UploadMesh(iter(requests), timeout=wp.RPC_TIMEOUT)
        header = pb.StreamHeader(source_mesh_id=source_id, target_mesh_id=target_id,
                                 frame_count=FRAMES)
        answers = wp.stream_transfer(stub, pb, header, frames)
        indices = [a.frame.index for a in answers if a.HasField("frame")]
        assert indices == list(range(FRAMES)), f"target {i}: frames {indices}"
        return len(indices)

    one_target()  # warm-up: threads, gRPC and allocator arenas exist from here on
    time.sleep(0.5)
    baseline = vm_rss_bytes(server.process.pid)
    after_load = next(e for e in server.events() if e.get("event") == "serving")
    sampler = Sampler(server.process.pid)
    sampler.start()
    deadline = time.monotonic() + SOAK_SECONDS
    streams, frames_back, failures = [0], [0], []

    def client() -> None:
        try:
            while time.monotonic() < deadline:
                answered = one_target()
                with counter_lock:
                    frames_back[0] += answered
                    streams[0] += 1
        except BaseException as e:  # noqa: BLE001  (reported below)
            failures.append(e)

    started = time.monotonic()
    threads = [threading.Thread(target=client) for _ in range(CLIENTS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=SOAK_SECONDS + 120)
    ran = time.monotonic() - started
    sampler.stop_event.set()
    sampler.join(timeout=5)
    channel.close()
    assert not failures, failures

    m = metrics(server)
    budget = (PREPARED_MIB + UPLOAD_MIB) * MIB
    rss = [r for _, r in sampler.samples]
    assert rss, "no VmRSS sample"
    peak = max(rss)
    half = len(rss) // 2
    first_half, second_half = max(rss[:half] or rss), max(rss[half:])
    prepared_bytes = cl.metric_sum(m, "rigless_cache_bytes", kind="prepared")
    upload_bytes = cl.metric_sum(m, "rigless_cache_bytes", kind="upload")
    report = {
        "seconds": round(ran, 1),
        "streams": streams[0],
        "frames": frames_back[0],
        "distinct_targets": streams[0] + 1,
        "cache_budget_mib": {"prepared": PREPARED_MIB, "upload": UPLOAD_MIB},
        "baseline_rss_mib": round(baseline / MIB, 1),
        "peak_rss_mib": round(peak / MIB, 1),
        "peak_minus_baseline_mib": round((peak - baseline) / MIB, 1),
        "allowed_peak_mib": round((baseline + budget + OVERHEAD_MIB * MIB) / MIB, 1),
        "first_half_peak_mib": round(first_half / MIB, 1),
        "second_half_peak_mib": round(second_half / MIB, 1),
        "cache_bytes_end_mib": {"prepared": round(prepared_bytes / MIB, 2),
                                "upload": round(upload_bytes / MIB, 2)},
        "evictions": cl.metric_sum(m, "rigless_cache_evictions_total"),
        "builds": cl.metric_sum(m, "rigless_cache_builds_total"),
        "rss_samples": len(rss),
        "model": after_load.get("model"),
    }
    print("  soak: " + json.dumps(report))
    if os.environ.get("RIGLESS_SOAK_REPORT"):
        Path(os.environ["RIGLESS_SOAK_REPORT"]).write_text(json.dumps(report, indent=2) + "\n")

    assert streams[0] >= 10, f"only {streams[0]} streams in {ran:.0f} s: {report}"
    assert report["evictions"] > 0, f"the cache never evicted; raise the load: {report}"
    assert prepared_bytes <= PREPARED_MIB * MIB and upload_bytes <= UPLOAD_MIB * MIB, report
    assert peak <= baseline + budget + OVERHEAD_MIB * MIB, f"peak VmRSS over the bound: {report}"
    assert second_half <= first_half + LEAK_MIB * MIB, f"VmRSS still growing: {report}"
    assert cl.metric_sum(m, "rigless_streams_in_flight") == 0, report
