"""Security properties checked against a real rigless-server process.

* The bearer token is read from a file and never logged: calls without it, with a near miss
  (same length, last character changed) and with the right one; the server runs at
  --log-level=debug and neither the token nor the guess appears in its log, nor in the
  output of `rigless_load --token-file` (the client).
* The metrics endpoint is a separate port: /metrics answers there and not on the API port,
  gRPC answers on the API port and not there, and no mesh id appears in the metrics.

Elsewhere: TLS and mTLS with openssl-made certificates (server/service_test.cc
ServiceTlsTest.TlsAndMutualTls: a client without a certificate and a plaintext client are
refused); the bearer token required (ServiceAuthTest.BearerTokenIsRequired); the token file
parsing (server/flags_test.cc); the container runs as uid 10001, not root
(tests/deploy/test_dockerfile.py).
"""

from __future__ import annotations

import http.client
import secrets
import subprocess
import urllib.error
from pathlib import Path
from types import SimpleNamespace

import grpc
import pytest

import cluster as cl
import test_wire_protocol as wp
from hardening import wire_conftest


def test_bearer_token_is_required_and_never_logged(
        server_binary: Path, protos: SimpleNamespace, tmp_path: Path) -> None:
    pb = protos.pb
    token = "rgl-" + secrets.token_hex(16)
    near_miss = token[:-1] + ("0" if token[-1] != "0" else "1")
    token_file = tmp_path / "token"
    token_file.write_text(token + "\n")
    server = wire_conftest.start_server(server_binary, tmp_path, {
        "auth-token-file": token_file, "log-level": "debug", "replica": "auth"})
    try:
        channel = server.connect()
        stub = protos.grpc.RetargetStub(channel)
        for metadata in (None, [("authorization", f"Bearer {near_miss}")],
                         [("authorization", token)], [("authorization", f"bearer {token}")]):
            error = wp.rpc_error(stub.GetModelInfo, pb.GetModelInfoRequest(), timeout=30,
                                 metadata=metadata)
            assert error.code() == grpc.StatusCode.UNAUTHENTICATED, (metadata, error)
            assert token not in (error.details() or "")
        good = [("authorization", f"Bearer {token}")]
        assert stub.GetModelInfo(pb.GetModelInfoRequest(), timeout=30, metadata=good).replica == "auth"
        data = wp.draco_bytes(wp.SOURCE)
        requests = wp.upload_requests(pb, data, wp.mesh_id_of(data), "auth source")
        stub.UploadMesh(iter(requests), timeout=30, metadata=good)
        channel.close()

        client_output = ""  # `rigless_load` needs the load binary and assimp-testmodels' meshes
        if cl.load_binary().is_file() and Path(
                "/usr/share/assimp/models/X/BCN_Epileptic.X").is_file():
            load = subprocess.run(
                [str(cl.load_binary()), "--server", server.address, "--streams", "1",
                 "--rounds", "1", "--frames", "3", "--targets", "1", "--token-file",
                 str(token_file)], capture_output=True, text=True, timeout=120)
            client_output = load.stdout + load.stderr
            assert load.returncode == 0, client_output
    finally:
        code = server.stop()
    log = server.log_text()
    assert code == 0, log
    events = [e.get("event") for e in server.events()]
    assert "serving" in events and "mesh_uploaded" in events, events
    assert '"auth":true' in log.replace(" ", ""), "the serving line says whether auth is on"
    for secret in (token, near_miss, token[4:]):
        assert secret not in log, "the token (or a guess at it) is in the server log"
        assert secret not in client_output, "the token is in the client's output"
    print(f"  {len(log.splitlines())} log lines at debug level, {len(events)} events: no token")


def test_metrics_port_is_separate_from_the_api_port(
        server_binary: Path, protos: SimpleNamespace, tmp_path: Path) -> None:
    pb = protos.pb
    server = wire_conftest.start_server(server_binary, tmp_path, {"replica": "ports"})
    try:
        api, metrics = server.port, int(server.serving["metrics_port"])
        assert api != metrics
        channel = server.connect()
        stub = protos.grpc.RetargetStub(channel)
        data = wp.draco_bytes(wp.SOURCE)
        wp.upload(stub, pb, data, "ports source")
        channel.close()
        text = cl.http_get(f"http://127.0.0.1:{metrics}/metrics")
        assert "rigless_requests_total" in text
        assert wp.mesh_id_of(data) not in text and wp.mesh_id_of(data)[:12] not in text, \
            "mesh ids must not be metric labels"
        # gRPC's HTTP/2 server answers an HTTP/1.1 request with its SETTINGS frame, or closes.
        with pytest.raises((urllib.error.URLError, http.client.HTTPException, OSError)):
            cl.http_get(f"http://127.0.0.1:{api}/metrics", timeout=5)
        wrong = grpc.insecure_channel(f"127.0.0.1:{metrics}")
        try:
            error = wp.rpc_error(protos.grpc.RetargetStub(wrong).GetModelInfo,
                                 pb.GetModelInfoRequest(), timeout=5)
            assert error.code() in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.UNKNOWN,
                                    grpc.StatusCode.INTERNAL, grpc.StatusCode.DEADLINE_EXCEEDED,
                                    grpc.StatusCode.UNIMPLEMENTED), error
        finally:
            wrong.close()
    finally:
        assert server.stop() == 0, server.log_text()
