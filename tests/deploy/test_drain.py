"""A replica drained behind the real HAProxy, and a second server started on a port in use.

Real processes (tests/deploy/cluster.py): rigless-server replicas on loopback, HAProxy on
deploy/haproxy/haproxy.cfg with its shipped health-check interval (1 s), `rigless_load` (the
C++ client library) and `rigless info` as clients. Needs the built rigless-server and
rigless (RIGLESS_BUILD_DIR, default build/release), haproxy and assimp-testmodels; a missing
one skips with a message saying how to get it, and fails under CI=true.

Both tests run the replicas with their default --drain-delay, so the same test can be run
against an older build (RIGLESS_BUILD_DIR) to see the failure it guards against.
"""

from __future__ import annotations

import datetime
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "testing"))
from pytest_support import missing  # noqa: E402
import cluster as cl  # noqa: E402

CI = os.environ.get("CI") == "true"
TEST_TIMEOUT_SECONDS = 150


@pytest.fixture(autouse=True)
def prerequisites() -> Iterator[None]:
    problems = cl.missing_prerequisites(need_prometheus=False)
    if problems:
        missing("drain tests need: " + "; ".join(problems))
    cl.interrupt_on_sigterm()
    with cl.alarm_after(TEST_TIMEOUT_SECONDS):
        yield


def timestamp(event: dict) -> float:
    """Seconds since the epoch of a log line's "ts" ("2026-12-13T13:40:02.114Z")."""
    return datetime.datetime.fromisoformat(event["ts"].replace("Z", "+00:00")).timestamp()


def test_new_calls_during_a_drain_all_succeed(tmp_path: Path) -> None:
    """SIGTERM on the replica that a target hashes to, while a client keeps opening new calls
    for that target through HAProxy: every call succeeds.

    The client is `rigless_load` with one target and two workers, each opening stream after
    stream (HasMeshes, then StreamTransfer; 5 frames each), so new calls start every few
    milliseconds from before the signal until well after it. A second `rigless_load` holds
    one long stream on the replica meanwhile, as real streams do: the replica is then still
    draining (up to --grace) when new calls arrive. HAProxy (health check every 1 s,
    fall 2) needs 2-4 s to see NOT_SERVING, and its consistent hashing sends every call for
    the target, retries included, to the draining replica until then. Before issue 17 the
    replica refused new calls at once ("replica r1 is shutting down; retry elsewhere") and
    the client gave up after 6 attempts in ~1.5 s. Now the replica keeps accepting for its
    --drain-delay (default 6 s) and refuses only afterwards, when HAProxy has moved on; the
    client's retries span several seconds in case it has not.
    """
    replicas = [cl.start_replica(tmp_path, f"r{i}") for i in (1, 2)]
    proxy = None
    run = None
    long = None
    try:
        proxy = cl.HAProxy(tmp_path, replicas, check_inter="1s")
        # Which replica the target hashes to, and how long a round takes here.
        warm = cl.run_load(proxy.address, tmp_path / "warm.json", timeout=60, streams=1, rounds=5,
                           frames=5, targets=1)
        assert warm.returncode == 0 and warm.summary.get("errors") == 0, warm.describe()
        per_round = warm.summary["seconds"] / 5
        (victim_name,) = warm.summary["streams_by_replica"]
        victim = next(r for r in replicas if r.name == victim_name)
        # A stream long enough to last through the drain (~30 s at the measured rate).
        long_frames = int(min(20000, max(2000, 30 * warm.summary["frames_per_second"])))
        long = cl.LoadRun(proxy.address, tmp_path / "long.json", timeout=120, streams=1,
                          rounds=1, frames=long_frames, targets=1)
        cl.wait_for(f"the long stream on {victim_name}",
                    lambda: victim.metric("rigless_streams_in_flight") >= 1, 30, 0.05,
                    lambda: long.process.log_text())
        # Enough rounds to keep opening calls for ~25 s: through the drain delay, the
        # refusals after it and the replica's exit.
        rounds = max(40, min(5000, int(25 / max(per_round, 0.002))))
        run = cl.LoadRun(proxy.address, tmp_path / "drain.json", timeout=120, streams=2,
                         rounds=rounds, frames=5, targets=1)
        cl.wait_for(f"streams on {victim_name}",
                    lambda: sum(e.get("event") == "stream_done" for e in victim.events()) >= 10,
                    30, 0.05, lambda: run.process.log_text())
        victim.process.popen.send_signal(signal.SIGTERM)
        signalled = time.time()
        code = victim.process.popen.wait(timeout=cl.STOP_TIMEOUT_SECONDS + 10)
        stopped = time.time()
        result = run.result()
        ended = time.time()
        long_result = long.result()
    finally:
        for load in (run, long):
            if load is not None and load.process.running():
                load.process.kill()
        if proxy is not None:
            proxy.stop()
        cl.stop_all([r.process for r in replicas])
    print(f"[drain] {result.output.strip()}")
    print(f"[long stream] {long_result.output.strip()}")
    events = victim.events()
    refusing = [timestamp(e) for e in events if e.get("event") == "refusing_new_calls"]
    accepted = [e for e in events if e.get("event") == "stream_done" and timestamp(e) > signalled]
    refused = [e for e in events if e.get("reason") == "SHUTTING_DOWN"]
    delay = f"{refusing[0] - signalled:.1f} s" if refusing else "none"
    print(f"  {victim_name}: {len(accepted)} streams ended after SIGTERM "
          f"({sum(e.get('code') == 'OK' for e in accepted)} OK), refusing new calls after {delay}, "
          f"{len(refused)} calls refused SHUTTING_DOWN, exit {code} {stopped - signalled:.1f} s "
          f"after SIGTERM; the client ran until {ended - signalled:.1f} s after it")
    s = result.summary
    assert result.returncode == 0 and s, result.describe()
    assert s["errors"] == 0, f"calls failed during the drain:\n{result.describe()}"
    assert s["frames"] == 2 * rounds * 5 and s["out_of_order"] == 0, result.describe()
    assert code == 0, f"{victim_name} did not drain and exit 0"
    assert len(s["streams_by_replica"]) == 2, f"the load never moved to the other replica: {s}"
    assert ended > stopped, "the client stopped before the drain was over: the test proves nothing"
    ls = long_result.summary
    assert long_result.returncode == 0 and ls["errors"] == 0, long_result.describe()
    assert ls["frames"] == long_frames and ls["out_of_order"] == 0, long_result.describe()


def test_a_second_server_on_a_port_in_use_fails_to_start(tmp_path: Path) -> None:
    """A second rigless-server on a port in use must not start (gRPC's SO_REUSEPORT let it
    share the port and take 4 of 6 new connections): it exits 1 saying 'address already in
    use', and every new connection still reaches the first."""
    first = cl.start_replica(tmp_path, "first")
    second = None
    try:
        env = {k: v for k, v in os.environ.items() if not k.startswith("RIGLESS_")}
        log_path = tmp_path / "second.log"
        with open(log_path, "wb") as log:
            second = subprocess.Popen(
                [str(cl.server_binary()), f"--listen={first.address}", "--metrics-listen=",
                 f"--model={cl.MODEL}", "--replica=second"],
                stdout=log, stderr=log, env=env, start_new_session=True)
        try:
            code = second.wait(timeout=60)
        except subprocess.TimeoutExpired:
            code = None
        log_text = log_path.read_text(errors="replace")
        assert code == 1, (f"a second server on {first.address} "
                           f"{'kept running' if code is None else f'exited with {code}'}:\n{log_text}")
        assert "address already in use" in log_text and "start_failed" in log_text, log_text
        for _ in range(6):
            info = subprocess.run([str(cl.rigless_binary()), "info", "--server", first.address],
                                  capture_output=True, text=True, timeout=30)
            assert info.returncode == 0, info.stdout + info.stderr
            assert 'replica: "first"' in info.stdout, info.stdout
    finally:
        if second is not None and second.poll() is None:
            second.kill()
            second.wait(timeout=10)
        first.process.stop()
