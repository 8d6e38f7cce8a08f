"""Slow, stalled and oversized clients are cut off by limits and deadlines; the server keeps serving.

One rigless-server with short deadlines (FLAGS: --first-message-timeout 1 s, --idle-timeout
1.5 s, --upload-timeout 4 s), --max-message-mib 1 and only 2 stream slots, so a stalled
client that were never cut off would block every later stream. Each test checks that the
call ends by the deadline (plus the watchdog's tick and scheduling slack), that the server
logged `client_timeout` saying what it waited for, that the stream slot is free again
(`rigless_streams_in_flight` back to 0) and that a normal stream still works.

The client sees CANCELLED (the server cancels the call: a pending read or a write the
client does not drain cannot be finished with a status); the server counts it as
DEADLINE_EXCEEDED in `rigless_requests_total` and logs it.
"""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Iterator

import grpc
import pytest

import cluster as cl
import test_wire_protocol as wp
from hardening import wire_conftest
from pytest_support import drains  # tests/testing, put on sys.path by hardening.py

FIRST, IDLE, UPLOAD = 1.0, 1.5, 4.0
FLAGS = {
    "first-message-timeout": FIRST,
    "idle-timeout": IDLE,
    "upload-timeout": UPLOAD,
    "max-message-mib": 1,
    "max-streams": 2,
    "threads": 1,
    "replica": "slow-clients",
}
SLACK = 2.5  # seconds past a deadline a cut-off may take (tick, scheduling on a loaded machine)


@pytest.fixture(scope="module")
def server(server_binary: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    process = wire_conftest.start_server(server_binary, tmp_path_factory.mktemp("slow"), FLAGS)
    with drains(process):
        yield process


@pytest.fixture(scope="module")
def stub(server: Any, protos: SimpleNamespace) -> Iterator[Any]:
    channel = server.connect()
    try:
        yield protos.grpc.RetargetStub(channel)
    finally:
        channel.close()


@pytest.fixture(scope="module")
def meshes(stub: Any, protos: SimpleNamespace) -> tuple[str, str]:
    ids = []
    for name, mesh in (("slow source", wp.SOURCE), ("slow target", wp.TARGET)):
        data = wp.draco_bytes(mesh)
        wp.upload(stub, protos.pb, data, name)
        ids.append(wp.mesh_id_of(data))
    return ids[0], ids[1]


def metric(server: Any, name: str, **labels: str) -> float:
    text = cl.http_get(f"http://127.0.0.1:{server.serving['metrics_port']}/metrics")
    return cl.metric_sum(cl.parse_metrics(text), name, **labels)


def timeouts_logged(server: Any) -> list[dict]:
    return [e for e in server.events() if e.get("event") == "client_timeout"]


def new_timeouts(server: Any, before: int, count: int) -> list[dict]:
    """The client_timeout lines logged after the first `before`, once there are `count`
    (the client may see the cancellation a moment before the server has logged it)."""
    def got() -> list[dict] | None:
        lines = timeouts_logged(server)[before:]
        return lines if len(lines) >= count else None
    return cl.wait_for(f"{count} client_timeout log line(s)", got, 10, 0.05,
                       lambda: str(timeouts_logged(server)))


def stalled(messages: list[Any], release: threading.Event, interval: float | None = None
            ) -> Iterator[Any]:
    """Yields `messages` (one every `interval` s if given), then blocks until `release`."""
    for m in messages:
        if release.is_set():
            return
        yield m
        if interval is not None:
            release.wait(interval)
    release.wait(120)


def expect_cut_off(call_and_consume, deadline: float) -> tuple[grpc.RpcError, float]:
    """Runs the call; it must fail (the server cancelled it) between deadline and deadline + SLACK."""
    start = time.monotonic()
    with pytest.raises(grpc.RpcError) as caught:
        call_and_consume()
    elapsed = time.monotonic() - start
    assert caught.value.code() == grpc.StatusCode.CANCELLED, caught.value
    assert deadline - 0.2 <= elapsed <= deadline + SLACK, f"cut off after {elapsed:.2f} s"
    return caught.value, elapsed


def assert_serving_again(server: Any, stub: Any, pb: Any, meshes: tuple[str, str]) -> None:
    cl.wait_for("rigless_streams_in_flight back to 0",
                lambda: metric(server, "rigless_streams_in_flight") == 0, 10)
    header = pb.StreamHeader(source_mesh_id=meshes[0], target_mesh_id=meshes[1], frame_count=2)
    frames = [wp.raw_frame(wp.bend_upper_half(wp.SOURCE.vertices, d)) for d in (0.0, 20.0)]
    answers = wp.stream_transfer(stub, pb, header, frames)
    assert [a.frame.index for a in answers if a.HasField("frame")] == [0, 1]


def test_streams_that_never_send_are_cut_off_and_free_their_slots(
        server: Any, stub: Any, protos: SimpleNamespace, meshes: tuple[str, str]) -> None:
    """Both stream slots taken by clients that open a stream and send nothing: cut after 1 s."""
    pb = protos.pb
    before = len(timeouts_logged(server))
    release = threading.Event()
    results: list[tuple[grpc.RpcError, float]] = []
    errors: list[BaseException] = []

    def hold() -> None:
        call = stub.StreamTransfer(stalled([], release), timeout=60)
        try:
            results.append(expect_cut_off(lambda: list(call), FIRST))
        except BaseException as e:  # noqa: BLE001  (reported below)
            errors.append(e)

    threads = [threading.Thread(target=hold) for _ in range(2)]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=FIRST + SLACK + 10)
    finally:
        release.set()
    assert not errors, errors
    assert len(results) == 2
    print(f"  silent streams cut off after {', '.join(f'{e:.2f} s' for _, e in results)}")
    logged = new_timeouts(server, before, 2)
    assert len(logged) == 2 and all("stream header" in e["waiting_for"] for e in logged), logged
    assert metric(server, "rigless_requests_total", method="StreamTransfer",
                  code="DEADLINE_EXCEEDED") >= 2
    assert_serving_again(server, stub, pb, meshes)


def test_stream_stalled_after_its_header_is_cut_off(
        server: Any, stub: Any, protos: SimpleNamespace, meshes: tuple[str, str]) -> None:
    pb = protos.pb
    before = len(timeouts_logged(server))
    release = threading.Event()
    header = pb.StreamHeader(source_mesh_id=meshes[0], target_mesh_id=meshes[1], frame_count=10)
    frame = pb.SourceFrame(index=0, positions=wp.raw_frame(wp.SOURCE.vertices).to_proto(pb))
    messages = [pb.StreamTransferRequest(header=header), pb.StreamTransferRequest(frame=frame)]
    answers: list[Any] = []

    def consume() -> None:
        for answer in stub.StreamTransfer(stalled(messages, release), timeout=60):
            answers.append(answer)

    try:
        _, elapsed = expect_cut_off(consume, IDLE)
    finally:
        release.set()
    # StreamStarted and frame 0 were answered, then the server waited for frame 1.
    assert [a.HasField("started") for a in answers] == [True, False], answers
    logged = new_timeouts(server, before, 1)
    assert len(logged) == 1 and "frame 1" in logged[0]["waiting_for"], logged
    print(f"  stream stalled after frame 0: cut off after {elapsed:.2f} s "
          f"(waiting for {logged[0]['waiting_for']})")
    assert_serving_again(server, stub, pb, meshes)


def test_upload_stalled_after_its_header_is_cut_off(
        server: Any, stub: Any, protos: SimpleNamespace, meshes: tuple[str, str]) -> None:
    pb = protos.pb
    before = len(timeouts_logged(server))
    data = wp.draco_bytes(wp.tube(radius=0.2, height=1.0, segments=10, rings=9, bulge=0.3))
    release = threading.Event()
    requests = wp.upload_requests(pb, data, wp.mesh_id_of(data), "stalled upload")[:2]
    try:
        _, elapsed = expect_cut_off(lambda: stub.UploadMesh(stalled(requests, release), timeout=60),
                                    IDLE)
    finally:
        release.set()
    logged = new_timeouts(server, before, 1)
    assert len(logged) == 1 and "upload chunk" in logged[0]["waiting_for"], logged
    print(f"  upload stalled after its first chunk: cut off after {elapsed:.2f} s")
    assert_serving_again(server, stub, pb, meshes)


def test_trickled_upload_is_cut_off_by_the_upload_deadline(
        server: Any, stub: Any, protos: SimpleNamespace, meshes: tuple[str, str]) -> None:
    """64-byte chunks every 0.5 s: each within --idle-timeout, the whole past --upload-timeout."""
    pb = protos.pb
    before = len(timeouts_logged(server))
    data = wp.draco_bytes(wp.tube(radius=0.2, height=1.0, segments=12, rings=11, bulge=0.2))
    release = threading.Event()
    requests = wp.upload_requests(pb, data, wp.mesh_id_of(data), "trickle", chunk_bytes=64)
    assert len(requests) * 0.5 > UPLOAD + SLACK, "the trickle must outlast the deadline"
    try:
        _, elapsed = expect_cut_off(
            lambda: stub.UploadMesh(stalled(requests, release, interval=0.5), timeout=120), UPLOAD)
    finally:
        release.set()
    logged = new_timeouts(server, before, 1)
    assert len(logged) == 1 and "whole upload" in logged[0]["waiting_for"], logged
    print(f"  trickled upload ({len(requests) - 1} chunks of 64 bytes, one per 0.5 s): cut off "
          f"after {elapsed:.2f} s")
    assert_serving_again(server, stub, pb, meshes)


def test_oversized_messages_are_refused(
        server: Any, stub: Any, protos: SimpleNamespace, meshes: tuple[str, str]) -> None:
    """Messages over --max-message-mib (1 MiB here) get RESOURCE_EXHAUSTED, unary or in a stream."""
    pb = protos.pb
    big_id = "0" * (2 << 20)
    error = wp.rpc_error(stub.HasMeshes, pb.HasMeshesRequest(mesh_ids=[big_id]), timeout=30)
    assert error.code() == grpc.StatusCode.RESOURCE_EXHAUSTED, error

    header = pb.StreamHeader(source_mesh_id=meshes[0], target_mesh_id=meshes[1], frame_count=1)
    huge = pb.EncodedPositions(encoding=0, vertex_count=len(wp.SOURCE.vertices),
                               data=b"\0" * (2 << 20))
    messages = iter([pb.StreamTransferRequest(header=header),
                     pb.StreamTransferRequest(frame=pb.SourceFrame(index=0, positions=huge))])
    with pytest.raises(grpc.RpcError) as caught:
        list(stub.StreamTransfer(messages, timeout=30))
    assert caught.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED, caught.value
    assert_serving_again(server, stub, pb, meshes)


def test_connection_without_http2_preface_is_closed(server: Any) -> None:
    """A TCP connection that never speaks HTTP/2 is closed after --first-message-timeout."""
    with socket.create_connection(("127.0.0.1", server.port), timeout=FIRST + SLACK + 5) as s:
        start = time.monotonic()
        received = 0
        try:
            while chunk := s.recv(1024):  # the server's SETTINGS may come first; then EOF
                received += len(chunk)
        except ConnectionResetError:
            pass
        elapsed = time.monotonic() - start
    assert elapsed <= FIRST + SLACK, f"closed only after {elapsed:.2f} s"
    print(f"  silent TCP connection closed after {elapsed:.2f} s ({received} bytes from the server)")
