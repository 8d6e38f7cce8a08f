"""Fault injection: each fault with the outcome it must have.

| fault | expected outcome | test |
|---|---|---|
| a replica SIGKILLed mid-stream and restarted on the same port (no proxy) | the client resumes every broken stream on the new process (re-uploading the meshes it lost): every frame once, in order | test_replica_killed_and_restarted_on_the_same_port |
| HAProxy SIGKILLed mid-stream and restarted on the same port | every stream resumes through the new proxy: every frame once, in order | test_proxy_restart_mid_stream_loses_nothing |
| the same during `rigless retarget` (the CLI) whose meshes were already on the replica | the CLI's summary reports the resume and the meshes uploaded again (it used to say only "0 of 2 meshes uploaded") | test_cli_reports_the_meshes_a_resume_uploaded_again |
| a client that disappears mid-stream (SIGKILL) | the server frees its stream slots, frames in flight and cache pins (metrics back to 0) and serves the next client | test_vanished_client_frees_its_slots_and_pins |
| a corrupt or truncated model file at start-up | a clear error naming the file, exit 1, nothing ever listens (so health is never SERVING) | test_corrupt_model_fails_start_up_and_never_listens |

Also elsewhere: a replica SIGKILLed behind HAProxy, streams resumed on another replica
(tests/deploy/test_multi_replica.py::test_killed_replica_streams_resume_elsewhere); the same
in process with the C++ client (server/service_test.cc ServiceResumeTest); a cancelled stream
freeing its slot (service_test.cc BadInputTest.CancelledStreamFreesItsSlot); a corrupt model
in process (service_test.cc ServiceStartTest.CorruptModelFailsToStart); SIGTERM drain
(ServiceShutdownTest). Clients that stall or send oversized messages: test_slow_clients.py.

The client is `rigless_load` (it checks that each stream's frames arrive exactly once and in
order), with --attempts 12 (backoff 50 ms doubling to 2 s: ~13 s of retrying) so that it
outlasts a restart.
"""

from __future__ import annotations

import os
import socket
import subprocess
import time
from pathlib import Path

import cluster as cl
from hardening import require_cluster_tools

FRAMES = 600  # per stream: long enough to be mid-stream when the fault hits
ATTEMPTS = 12
LOAD_TIMEOUT = 150


def served(replicas: list[cl.Replica]) -> float:
    total = 0.0
    for r in replicas:
        try:
            total += r.metric("rigless_frames_total")
        except OSError:
            pass
    return total


def assert_every_frame_once(result: cl.LoadResult, expected_frames: int) -> dict:
    s = result.summary
    assert result.returncode == 0 and s, result.describe()
    assert s["errors"] == 0 and s["out_of_order"] == 0, result.describe()
    assert s["frames"] == expected_frames, result.describe()
    return s


def test_replica_killed_and_restarted_on_the_same_port(tmp_path: Path) -> None:
    require_cluster_tools(need_haproxy=False)
    replica = cl.start_replica(tmp_path, "solo", threads=1)
    run = None
    try:
        run = cl.LoadRun(replica.address, tmp_path / "kill.json", LOAD_TIMEOUT, streams=2,
                         rounds=1, frames=FRAMES, targets=2, attempts=ATTEMPTS)
        cl.wait_for("50 frames served", lambda: served([replica]) >= 50, 60, 0.02,
                    lambda: run.process.log_text())
        before_kill = served([replica])
        replica.process.kill()
        killed_at = time.monotonic()
        restarted = cl.wait_for(
            "the replica to restart on its ports",
            lambda: cl._try_start(tmp_path, "solo", replica.port, replica.metrics_port, 1), 30, 0.1)
        restart_seconds = time.monotonic() - killed_at
        result = run.result()
        s = assert_every_frame_once(result, 2 * FRAMES)
        assert s["resumes"] >= 1, f"no stream resumed:\n{result.describe()}"
        assert s["reuploads"] >= 1, f"the new process had no meshes, yet nothing was re-uploaded:\n{result.describe()}"
        after = served([restarted])
        print(f"  killed after {before_kill:.0f} of {2 * FRAMES} frames, serving again "
              f"{restart_seconds:.2f} s later; {after:.0f} frames served by the new process; "
              f"resumes {s['resumes']}, re-uploads {s['reuploads']}; {s['frames']} frames "
              f"delivered exactly once")
        cl.stop_all([restarted.process])
        assert restarted.process.popen.returncode == 0
    finally:
        if run is not None and run.process.running():
            run.process.kill()
        cl.stop_all([replica.process])


def test_cli_reports_the_meshes_a_resume_uploaded_again(tmp_path: Path) -> None:
    require_cluster_tools(need_haproxy=False)
    replica = cl.start_replica(tmp_path, "solo", threads=1)
    restarted = None
    command = [str(cl.rigless_binary()), "retarget", "--server", replica.address,
               "--source", "/usr/share/assimp/models/X/BCN_Epileptic.X", "--clip", "Epileptisch",
               "--target", "/usr/share/assimp/models/X/Testwuson.X", "--frames", str(FRAMES),
               # The untrained tiny model's soft weights and wild transforms are not a top-8
               # skin (the CLI rightly refuses skinned output for them); this test is about
               # uploads and resumes, so it writes morph targets.
               "--output-mode", "morph"]
    env = {k: v for k, v in os.environ.items() if not k.startswith("RIGLESS_")}
    try:
        # The first run leaves both meshes on the replica: the second one uploads none...
        first = subprocess.run([*command, "--out", str(tmp_path / "first.glb")], env=env,
                               capture_output=True, text=True, timeout=LOAD_TIMEOUT)
        assert first.returncode == 0, first.stdout + first.stderr
        log = tmp_path / "second.log"
        with open(log, "w") as out:
            second = subprocess.Popen([*command, "--out", str(tmp_path / "second.glb")], env=env,
                                      stdout=out, stderr=subprocess.STDOUT)
        try:
            cl.wait_for("the second run's frames", lambda: served([replica]) >= FRAMES + 50, 60,
                        0.02, lambda: log.read_text())
            # ...until its replica is replaced by a fresh process mid-stream.
            replica.process.kill()
            restarted = cl.wait_for(
                "the replica to restart on its ports",
                lambda: cl._try_start(tmp_path, "solo", replica.port, replica.metrics_port, 1),
                30, 0.1)
            code = second.wait(timeout=LOAD_TIMEOUT)
        finally:
            if second.poll() is None:
                second.kill()
        output = log.read_text()
        print(output)
        assert code == 0, output
        assert "0 of 2 meshes uploaded" in output, output
        summary = next(line for line in output.splitlines() if line.startswith("retargeted"))
        assert "meshes uploaded again" in summary and "resume" in summary, (
            f"the summary does not say that the resume uploaded the meshes again: {summary}")
    finally:
        cl.stop_all([p.process for p in (replica, restarted) if p is not None])


def test_proxy_restart_mid_stream_loses_nothing(tmp_path: Path) -> None:
    require_cluster_tools(need_haproxy=True)
    c = cl.Cluster(tmp_path, replicas=2, prometheus=False, threads=1)
    run = None
    try:
        run = cl.LoadRun(c.address, tmp_path / "proxy.json", LOAD_TIMEOUT, streams=2, rounds=1,
                         frames=FRAMES, targets=2, attempts=ATTEMPTS)
        cl.wait_for("50 frames served", lambda: served(c.replicas) >= 50, 60, 0.02,
                    lambda: run.process.log_text())
        before = served(c.replicas)
        old_pid = c.haproxy.process.pid
        started = time.monotonic()
        c.restart_proxy()
        restart_seconds = time.monotonic() - started
        result = run.result()
        s = assert_every_frame_once(result, 2 * FRAMES)
        assert s["resumes"] >= 1, f"no stream resumed after the proxy restart:\n{result.describe()}"
        print(f"  haproxy {old_pid} killed after {before:.0f} of {2 * FRAMES} frames; new "
              f"{c.haproxy.process.pid} serving {restart_seconds:.2f} s later; resumes "
              f"{s['resumes']}, re-uploads {s['reuploads']}; {s['frames']} frames delivered "
              f"exactly once; streams_by_replica {s['streams_by_replica']}")
    finally:
        if run is not None and run.process.running():
            run.process.kill()
        c.stop()


def test_vanished_client_frees_its_slots_and_pins(tmp_path: Path) -> None:
    require_cluster_tools(need_haproxy=False)
    replica = cl.start_replica(tmp_path, "solo", threads=1)
    try:
        run = cl.LoadRun(replica.address, tmp_path / "vanish.json", LOAD_TIMEOUT, streams=2,
                         rounds=1, frames=5000, targets=2, window=4)
        try:
            cl.wait_for("2 streams in flight with frames served",
                        lambda: replica.metric("rigless_streams_in_flight") == 2
                        and replica.metric("rigless_frames_total") >= 20, 60, 0.02,
                        lambda: run.process.log_text())
            pinned = replica.metric("rigless_cache_entries", state="pinned")
            run.process.kill()  # SIGKILL: no half-close, no cancel; the kernel closes its sockets
        finally:
            if run.process.running():
                run.process.kill()
        killed = time.monotonic()

        def released() -> bool:
            m = replica.metrics()
            return all(cl.metric_sum(m, name, **labels) == 0 for name, labels in (
                ("rigless_streams_in_flight", {}), ("rigless_frames_in_flight", {}),
                ("rigless_cache_entries", {"state": "pinned"})))

        cl.wait_for("streams, frames in flight and pins back to 0", released, 20, 0.05,
                    lambda: str(replica.metrics()))
        release_seconds = time.monotonic() - killed
        done = [e for e in replica.events() if e.get("event") == "stream_done"]
        assert len(done) == 2 and all(e["code"] == "CANCELLED" for e in done), done
        print(f"  client killed with 2 streams in flight ({pinned:.0f} pinned cache entries, "
              f"{sum(e['frames'] for e in done)} frames answered); slots and pins free "
              f"{release_seconds:.2f} s later")
        result = cl.run_load(replica.address, tmp_path / "after.json", timeout=LOAD_TIMEOUT,
                             streams=2, rounds=1, frames=20, targets=2)
        assert_every_frame_once(result, 40)
    finally:
        cl.stop_all([replica.process])
    assert replica.process.popen.returncode == 0


def test_corrupt_model_fails_start_up_and_never_listens(tmp_path: Path) -> None:
    require_cluster_tools(need_haproxy=False)
    good = cl.MODEL.read_bytes()
    cases = {
        "garbage.safetensors": b"this is not a safetensors file\n" * 10,
        "truncated.safetensors": good[: len(good) // 2],
        "empty.safetensors": b"",
    }
    for name, data in cases.items():
        path = tmp_path / name
        path.write_bytes(data)
        port = cl.free_port()
        log = tmp_path / f"{name}.log"
        with open(log, "wb") as out:
            process = subprocess.Popen(
                [str(cl.server_binary()), f"--model={path}", f"--listen=127.0.0.1:{port}",
                 "--metrics-listen=127.0.0.1:0", "--threads=1"],
                stdout=out, stderr=out, stdin=subprocess.DEVNULL)
        connects = 0
        deadline = time.monotonic() + 30
        while process.poll() is None and time.monotonic() < deadline:
            with socket.socket() as s:
                s.settimeout(0.2)
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    connects += 1
            time.sleep(0.01)
        if process.poll() is None:
            process.kill()
        code = process.wait(timeout=10)
        text = log.read_text(errors="replace")
        assert code == 1, f"{name}: exit {code}\n{text}"
        assert '"event":"start_failed"' in text and str(path) in text, f"{name}:\n{text}"
        assert '"serving"' not in text, text
        assert connects == 0, f"{name}: something listened on {port} during start-up"
        health = subprocess.run([str(cl.rigless_binary()), "health", "--server",
                                 f"127.0.0.1:{port}", "--timeout", "1"],
                                capture_output=True, text=True, timeout=30)
        assert health.returncode != 0, health
        error = next(line for line in text.splitlines() if "start_failed" in line)
        print(f"  {name}: exit {code}, {error.strip()}")
