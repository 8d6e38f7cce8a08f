"""Several rigless-server replicas behind a real HAProxy, scraped by a real Prometheus.

The multi-replica story of docs/architecture.md ("Scaling out") on one machine: three
`rigless-server` processes on 127.0.0.1 (r1..r3, tiny model, one worker thread each), HAProxy
running deploy/haproxy/haproxy.cfg unchanged (h2c in and out, `balance hdr(x-rigless-target)`,
`hash-type consistent`, `hash-balance-factor`; its variables point it at the replicas), and
Prometheus scraping the replicas' metrics ports every second. `rigless_load` is the client.
The processes are managed by tests/deploy/cluster.py (also used by bench/load/run.py).

Needs the built rigless-server and rigless (RIGLESS_BUILD_DIR, default build/release),
haproxy, prometheus and assimp-testmodels (rigless_load's default meshes). A missing one skips
the module with a message saying how to get it; under CI=true it fails instead.

The tests share one cluster and leave it serving (test 2 restarts the replica it kills; test 3
leaves a 4th replica in), so each also passes alone (`-k`) and in any order.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Iterator

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "testing"))
from pytest_support import missing  # noqa: E402
import cluster as cl  # noqa: E402  (tests/deploy/cluster.py, shared with bench/load/run.py)

CI = os.environ.get("CI") == "true"
TEST_TIMEOUT_SECONDS = 100  # a hard bound per test (SIGALRM), on top of every wait's own
LOAD_TIMEOUT_SECONDS = 60  # one `rigless_load` run


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[cl.Cluster]:
    problems = cl.missing_prerequisites()
    if problems:
        missing("multi-replica tests need: " + "; ".join(problems))
    cl.interrupt_on_sigterm()
    folder = tmp_path_factory.mktemp("cluster")
    c = cl.Cluster(folder, replicas=3, prometheus=True, threads=1)
    try:
        yield c
    finally:
        running = [r for r in c.replicas if r.running()]
        c.stop()
    codes = {r.name: r.process.popen.returncode for r in running}
    assert all(code == 0 for code in codes.values()), (
        f"replicas did not drain and exit 0 on SIGTERM: {codes}; logs in {folder}")


@pytest.fixture(autouse=True)
def hard_timeout() -> Iterator[None]:
    """Fails a test that runs past TEST_TIMEOUT_SECONDS (every wait has its own deadline too)."""
    with cl.alarm_after(TEST_TIMEOUT_SECONDS):
        yield


def scrape(replicas: list[cl.Replica]) -> dict[str, dict]:
    """Every live replica's /metrics, parsed, by replica name."""
    return {r.name: r.metrics() for r in replicas if r.running()}


def delta(after: dict[str, dict], before: dict[str, dict], name: str) -> float:
    return sum(cl.metric_sum(after[r], name) - cl.metric_sum(before.get(r, {}), name)
               for r in after)


def load(c: cl.Cluster, tmp_path: Path, tag: str, **kwargs) -> cl.LoadResult:
    result = cl.run_load(c.address, tmp_path / f"{tag}.json", timeout=LOAD_TIMEOUT_SECONDS, **kwargs)
    print(f"[{tag}] {result.output.strip()}")
    return result


def assert_clean(result: cl.LoadResult) -> None:
    s = result.summary
    assert result.returncode == 0 and s, result.describe()
    assert s["errors"] == 0 and s["out_of_order"] == 0, result.describe()
    expected = s["streams"] * s["rounds"] * s["frames_per_stream"]
    assert s["frames"] == expected, f"{s['frames']} frames answered, {expected} sent\n{result.describe()}"


def print_placement(c: cl.Cluster, since: dict[str, int], after: dict, before: dict) -> None:
    print("  target -> replica (StreamTransfer calls):")
    for target, by_replica in cl.targets_by_replica(c.replicas, since).items():
        print(f"    {target}: {by_replica}")
    frames = {r: cl.metric_sum(after[r], "rigless_frames_total") -
              cl.metric_sum(before.get(r, {}), "rigless_frames_total") for r in after}
    print(f"  rigless_frames_total by replica (this run): {frames}")


# ---------------------------------------------------------------------------------------


def warm_ratio(after: dict, before: dict) -> tuple[float, float, float, float]:
    """(warm ratio, Δhits, Δmisses, Δbuilds) of a run; see test_affinity_..."""
    hits = delta(after, before, "rigless_cache_hits_total")
    misses = delta(after, before, "rigless_cache_misses_total")
    builds = delta(after, before, "rigless_cache_builds_total")
    lookups = hits + misses
    return ((hits - builds) / lookups if lookups else 0.0), hits, misses, builds


def measured_run(c: cl.Cluster, tmp_path: Path, tag: str, shape: dict):
    """One clean load run; returns (result, warm ratio, Δhits, Δmisses, Δbuilds, placement)."""
    since = cl.event_counts(c.replicas)
    before = scrape(c.replicas)
    result = load(c, tmp_path, tag, **shape)
    assert_clean(result)
    after = scrape(c.replicas)
    warm, hits, misses, builds = warm_ratio(after, before)
    placement = cl.targets_by_replica(c.replicas, since)
    print(f"  {tag}: Δhits {hits:.0f}, Δmisses {misses:.0f}, Δbuilds {builds:.0f}: warm ratio "
          f"{warm:.3f} (hits/(hits+misses) {hits / max(hits + misses, 1):.3f}); resumes "
          f"{result.summary['resumes']}, re-uploads {result.summary['reuploads']}; "
          f"streams_by_replica {result.summary['streams_by_replica']}")
    print_placement(c, since, after, before)
    expected = 2 * shape["streams"] * shape["rounds"]
    assert hits + misses >= expected, f"{hits + misses} cache lookups, expected ≥ {expected}"
    return result, warm, hits, misses, builds, placement


def test_affinity_keeps_targets_on_the_replica_that_has_them(cluster: cl.Cluster, tmp_path: Path):
    """After a warm-up run, ≥ 90 % of a run's mesh lookups find a mesh prepared before it.

    The ratio ("warm ratio"): every StreamTransfer looks its source and target up in the
    replica's cache: a hit (`rigless_cache_hits_total`) or a miss
    (`rigless_cache_misses_total`: answered NOT_FOUND; the client re-uploads and the retried
    call hits). Before a stream the client asks HasMeshes and uploads what is missing; an
    upload prepares the mesh (`rigless_cache_builds_total`) and counts neither a hit nor a
    miss, and the stream's lookup then hits the mesh just prepared. So hits/(hits+misses) is
    ~100 % whatever the routing; affinity shows in how few meshes had to be prepared again.
    Summed over the replicas, Δ = after − before the run:

        warm ratio = (Δhits − Δbuilds) / (Δhits + Δmisses)

    = the share of lookups answered by a mesh that was already prepared on that replica
    before the run (each build uses up the hit that follows it; a NOT_FOUND lookup and its
    retry count as two lookups, neither warm).

    Asserted on sequential streams (`--streams 1 --rounds 6 --frames 10 --targets 6`, warm-up
    then the same again): 1.0 expected, and every target on exactly one replica, the same
    in both runs (HasMeshes, UploadMesh and StreamTransfer of a target all hash to it).

    Then the concurrent shape (`--streams 4 --rounds 3 --frames 10 --targets 6`, warm-up then
    the same again), held to the same ≥ 90 %. This needs a loose load bound: with
    hash-balance-factor 150, 4 concurrent calls on 3 replicas let no replica hold more than 2,
    so a target's streams spilled onto other replicas by timing (warm ratio 0.74-1.0 in
    trials); deploy/haproxy/haproxy.cfg therefore uses 400 (1.000 in every run since).
    """
    c = cluster
    sequential = dict(streams=1, rounds=6, frames=10, targets=6)
    assert_clean(load(c, tmp_path, "sequential-warm-up", **sequential))
    since = cl.event_counts(c.replicas)
    assert_clean(load(c, tmp_path, "sequential-again", **sequential))
    first = cl.targets_by_replica(c.replicas, since)  # placement of that second run
    _, warm, hits, misses, builds, placement = measured_run(c, tmp_path, "sequential-measured",
                                                            sequential)
    assert warm >= 0.9, (f"warm ratio {warm:.3f} < 0.9 with one stream at a time: Δhits {hits}, "
                         f"Δmisses {misses}, Δbuilds {builds}\n{placement}")
    spread = {t: r for t, r in placement.items() if len(r) != 1}
    assert not spread, f"targets served by several replicas with one stream at a time: {spread}"
    moved = {t: (first.get(t), r) for t, r in placement.items() if set(first.get(t, {})) != set(r)}
    assert not moved, f"targets that changed replica between two identical runs: {moved}"

    concurrent = dict(streams=4, rounds=3, frames=10, targets=6)
    assert_clean(load(c, tmp_path, "concurrent-warm-up", **concurrent))
    _, warm, *_ , placement = measured_run(c, tmp_path, "concurrent-measured", concurrent)
    print(f"  concurrent (hash-balance-factor {cl.hash_balance_factor()}, {len(c.live_replicas())} "
          f"replicas): warm ratio {warm:.3f}; replicas per target "
          f"{ {t: len(r) for t, r in placement.items()} }")
    assert warm >= 0.9, f"warm ratio {warm:.3f} < 0.9 with 4 concurrent streams\n{placement}"


def test_killed_replica_streams_resume_elsewhere(cluster: cl.Cluster, tmp_path: Path):
    """SIGKILL the replica with the most streams in flight: every frame still arrives once.

    3 streams of 400 frames each (~1.5-4 s on one worker thread per replica); ~1 s in, the
    replica whose rigless_streams_in_flight is highest is killed. The client resumes each
    broken stream from its first unanswered frame through HAProxy (which retries a refused
    connection on another replica and takes the dead one out after two failed health
    checks), re-uploading the meshes on NOT_FOUND. rigless_load checks that each stream's
    frames arrive exactly once, in order. The killed replica is restarted on the same ports
    afterwards.
    """
    c = cluster
    FRAMES = 400
    before = scrape(c.replicas)
    run = cl.LoadRun(c.address, tmp_path / "kill.json", LOAD_TIMEOUT_SECONDS,
                     streams=3, rounds=1, frames=FRAMES, targets=3)
    victim = None
    try:
        time.sleep(1.0)

        def busiest():
            in_flight = {r.name: r.metric("rigless_streams_in_flight") for r in c.live_replicas()}
            name, n = max(in_flight.items(), key=lambda kv: kv[1])
            return (name, in_flight) if n > 0 else None

        name, in_flight = cl.wait_for("a replica with a stream in flight", busiest, 20, 0.05,
                                      lambda: run.process.log_text())
        victim = c.replica(name)
        served = victim.metric("rigless_frames_total") - \
            cl.metric_sum(before[name], "rigless_frames_total")
        victim.process.kill()
        print(f"  killed {name} (SIGKILL) {time.monotonic() - run.started:.2f} s into the run, "
              f"streams in flight {in_flight}, {served:.0f} frames of this run served there")
        result = run.result()
    finally:
        if run.process.running():
            run.process.kill()
    print(f"[kill] {result.output.strip()}")
    s = result.summary
    try:
        assert result.returncode == 0, result.describe()
        assert s["errors"] == 0 and s["out_of_order"] == 0, result.describe()
        assert s["frames"] == 3 * FRAMES, result.describe()
        assert s["resumes"] >= 1, f"no stream was resumed:\n{result.describe()}"
        assert set(s["streams_by_replica"]) - {name}, f"no stream call on another replica:\n{result.describe()}"
        print(f"  resumes {s['resumes']}, re-uploads {s['reuploads']}, "
              f"streams_by_replica {s['streams_by_replica']}")
    finally:
        if victim is not None:
            c.restart_replica(victim.name)


def test_scale_out_adds_a_replica_that_gets_traffic(cluster: cl.Cluster, tmp_path: Path):
    """A 4th replica joins through a graceful HAProxy reload and gets a share of 12 targets.

    The reload starts a new haproxy with RIGLESS_PROXY_SERVER_4 set, which takes the
    listening sockets over (-x, the runtime API socket) and soft-stops the old one (-sf).
    Streams open through the old process while it happens must finish cleanly; then a load
    over 12 targets must give the new replica frames (consistent hashing moves to it only the
    targets that now hash to it).
    """
    c = cluster
    if len(c.replicas) < 4:
        old_pid = c.haproxy.process.pid
        during = cl.LoadRun(c.address, tmp_path / "during-reload.json", LOAD_TIMEOUT_SECONDS,
                            streams=2, rounds=1, frames=200, targets=2)
        try:
            cl.wait_for("the streams to start", lambda: any(
                r.metric("rigless_streams_in_flight") > 0 for r in c.live_replicas()), 20, 0.05,
                lambda: during.process.log_text())
            c.add_replica()
            result = during.result()
        finally:
            if during.process.running():
                during.process.kill()
        print(f"  haproxy reloaded: pid {old_pid} -> {c.haproxy.process.pid}, old one "
              f"{'exited' if not c.haproxy.old[-1].running() else 'still finishing'}; servers "
              f"{c.haproxy.server_status()}")
        print(f"[during reload] {result.output.strip()}")
        assert_clean(result)
    newest = c.replicas[3]
    since = cl.event_counts(c.replicas)
    before = scrape(c.replicas)
    result = load(c, tmp_path, "scale-out", streams=4, rounds=3, frames=10, targets=12)
    assert_clean(result)
    after = scrape(c.replicas)
    print_placement(c, since, after, before)
    served = cl.metric_sum(after[newest.name], "rigless_frames_total") - \
        cl.metric_sum(before[newest.name], "rigless_frames_total")
    assert served > 0, (f"{newest.name} served no frame after the reload:\n{result.describe()}\n"
                        f"{c.haproxy.server_status()}")


def test_prometheus_scrapes_every_replica(cluster: cl.Cluster, tmp_path: Path):
    """Prometheus has rigless_frames_total of every live replica, > 0 where it served."""
    c = cluster
    if not any(cl.metric_sum(m, "rigless_frames_total") > 0 for m in scrape(c.replicas).values()):
        assert_clean(load(c, tmp_path, "prometheus", streams=2, rounds=1, frames=5, targets=2))
    live = c.live_replicas()
    direct = {r.metrics_address: r.metric("rigless_frames_total") for r in live}
    served = {instance for instance, frames in direct.items() if frames > 0}
    assert served, f"no replica has served a frame: {direct}"

    def complete():
        got = {s["metric"].get("instance"): float(s["value"][1])
               for s in c.prometheus.query("rigless_frames_total")}
        ok = set(direct) <= set(got) and all(got[i] > 0 for i in served)
        return got if ok else None

    got = cl.wait_for("prometheus to have rigless_frames_total of every replica", complete, 20, 0.5,
                      lambda: f"direct {direct}, prometheus "
                              f"{c.prometheus.query('rigless_frames_total')}")
    names = {r.metrics_address: r.name for r in live}
    print("  prometheus rigless_frames_total: " +
          ", ".join(f"{names.get(i, i)}={v:.0f}" for i, v in sorted(got.items())))
