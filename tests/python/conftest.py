"""Fixtures for the wire-protocol tests: generated stubs and a real rigless-server process.

What these tests need from outside this folder is the built server (RIGLESS_BUILD_DIR,
default build/release, relative to the repository root), protoc and the tiny model. A
missing one skips the tests with a message saying how to get it, except under CI
(CI=true), where it is a failure: CI builds everything first (training/tests/requirements.py
follows the same convention for the native module).
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Iterator

import grpc
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "testing"))
from pytest_support import REPO, build_dir, drains, missing  # noqa: E402

PROTOS = ("rigless/v1/rigless.proto", "google/rpc/status.proto")
MODEL = REPO / "models" / "tiny" / "model.safetensors"
GRACE_SECONDS = 5  # --grace: a drain with nothing in flight takes milliseconds
START_TIMEOUT_SECONDS = 60  # loading the tiny model takes well under a second
STOP_TIMEOUT_SECONDS = GRACE_SECONDS + 15

# Flags the shared server runs with. The limits are deliberately not the defaults so that
# GetModelInfo is seen to report what the server was configured with.
SERVER_LIMITS = {
    "max-vertices": 100_000,
    "max-faces": 200_000,
    "max-upload-mib": 8,
    "max-frames-per-stream": 1_000,
    "max-streams": 4,
}
REPLICA = "pytest-replica"


# ---------------------------------------------------------------------------------------
# Generated stubs


def _protoc_command(out: Path) -> list[str]:
    """The code generator to run.

    Debian 12's system protoc (protobuf-compiler 3.21.12) is the same release as the
    python3-protobuf runtime, and scripts/install-deps installs it with the
    grpc_python_plugin for the C++ build anyway, so it is preferred. Debian's
    python3-grpc-tools is 1.14 and bundles protoc 3.5.1, which writes the old style of
    _pb2 module that builds descriptors by hand; protobuf 3.21's C++ runtime still
    imports that (it exempts files named *_pb2.py), so it is only the fallback for a
    machine without protoc.
    """
    plugin = Path("/usr/bin/grpc_python_plugin")
    protoc = shutil.which("protoc")
    common = ["-I", str(REPO / "proto"), f"--python_out={out}", f"--grpc_python_out={out}"]
    if protoc is not None and plugin.is_file():
        return [protoc, f"--plugin=protoc-gen-grpc_python={plugin}", *common, *PROTOS]
    try:
        importlib.import_module("grpc_tools.protoc")
    except ImportError:
        missing(
            "neither protoc with /usr/bin/grpc_python_plugin nor grpc_tools is installed "
            "(apt-get install protobuf-compiler protobuf-compiler-grpc)"
        )
    return [sys.executable, "-m", "grpc_tools.protoc", *common, *PROTOS]


@pytest.fixture(scope="session")
def protos(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """The rigless.v1 and google.rpc modules, generated from proto/ into a temporary folder.

    Generated at test time, never checked in, so the test always speaks the proto in this
    checkout. Returns pb (rigless_pb2), grpc (rigless_pb2_grpc) and status (status_pb2).
    """
    out = tmp_path_factory.mktemp("protos")
    command = _protoc_command(out)
    result = subprocess.run(command, cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 0, f"{' '.join(command)} failed:\n{result.stderr}"
    # `google` is a namespace package in Debian's python3-protobuf, so google.rpc from
    # `out` sits next to the installed google.protobuf.
    sys.path.insert(0, str(out))
    return SimpleNamespace(
        pb=importlib.import_module("rigless.v1.rigless_pb2"),
        grpc=importlib.import_module("rigless.v1.rigless_pb2_grpc"),
        status=importlib.import_module("google.rpc.status_pb2"),
    )


# ---------------------------------------------------------------------------------------
# Server process


@dataclass
class ServerProcess:
    """A running rigless-server and the JSON lines it has logged (kept in a file).

    stderr goes to a file rather than a pipe so that nothing has to drain it while a test
    runs, and so that it is still there to read when a test fails.
    """

    process: subprocess.Popen[bytes]
    flags: dict[str, object]  # what it was started with, by flag name ("max-vertices": 100000)
    log_path: Path
    serving: dict[str, Any] = field(default_factory=dict)  # the "serving" log line

    @property
    def port(self) -> int:
        return int(self.serving["port"])

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def log_text(self) -> str:
        return self.log_path.read_text(errors="replace")

    def events(self) -> list[dict[str, Any]]:
        """Every JSON log line so far (lines that are not JSON are skipped)."""
        out = []
        for line in self.log_text().splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return out

    def connect(self) -> grpc.Channel:
        """An insecure channel to the server, connected (so a first call never races startup)."""
        channel = grpc.insecure_channel(self.address)
        try:
            grpc.channel_ready_future(channel).result(timeout=10)
        except grpc.FutureTimeoutError:
            channel.close()
            raise AssertionError(f"cannot connect to {self.address}:\n{self.log_text()}")
        return channel

    def wait_for_exit(self) -> int:
        """The exit status, once the process has ended (after a SIGTERM sent elsewhere)."""
        return self.process.wait(timeout=STOP_TIMEOUT_SECONDS)

    def stop(self) -> int:
        """SIGTERM, wait for the drain, then SIGKILL if it hangs; returns the exit status.

        A hang is reported as -SIGKILL, so a caller asserting 0 sees it.
        """
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=STOP_TIMEOUT_SECONDS)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        return self.process.returncode


def start_server(binary: Path, folder: Path, extra_flags: dict[str, object]) -> ServerProcess:
    """Starts rigless-server on free loopback ports and waits for its "serving" log line.

    Port 0 lets the kernel choose, so parallel runs never collide; the chosen ports are
    only known from the log. The environment is stripped of RIGLESS_* variables because
    every flag can also be set through one (an exported RIGLESS_AUTH_TOKEN_FILE would
    change what the tests see).
    """
    flags: dict[str, object] = {
        "listen": "127.0.0.1:0",
        "metrics-listen": "127.0.0.1:0",
        "model": MODEL,
        "threads": 2,
        "grace": GRACE_SECONDS,
        # No proxy in front of these servers: a short drain delay keeps stops quick while
        # still going through it.
        "drain-delay": 0.5,
        **extra_flags,
    }
    command = [str(binary), *(f"--{name}={value}" for name, value in flags.items())]
    env = {k: v for k, v in os.environ.items() if not k.startswith("RIGLESS_")}
    log_path = folder / "server.log"
    with open(log_path, "wb") as log:
        process = subprocess.Popen(
            command, cwd=REPO, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=log
        )
    server = ServerProcess(process, flags, log_path)
    try:
        deadline = time.monotonic() + START_TIMEOUT_SECONDS
        while not server.serving:
            server.serving = next((e for e in server.events() if e.get("event") == "serving"), {})
            if server.serving:
                break
            if process.poll() is not None:
                raise AssertionError(
                    f"rigless-server exited with {process.returncode} before serving:\n"
                    f"{server.log_text()}"
                )
            if time.monotonic() > deadline:
                raise AssertionError(
                    f"rigless-server did not log 'serving' in {START_TIMEOUT_SECONDS} s:\n"
                    f"{server.log_text()}"
                )
            time.sleep(0.05)
    except BaseException:
        server.stop()
        raise
    return server


@pytest.fixture(scope="session")
def server_binary() -> Path:
    """The built rigless-server (skips, or fails under CI, when it is not built)."""
    binary = build_dir() / "server" / "rigless-server"
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        missing(
            f"rigless-server not built at {binary}; build it with `cmake --preset release && "
            f"cmake --build --preset release --target rigless-server` (or point "
            f"RIGLESS_BUILD_DIR at a build folder that has server/rigless-server)"
        )
    if not MODEL.is_file():
        missing(f"model {MODEL} missing (it is checked in; is the checkout complete?)")
    return binary


@pytest.fixture(scope="session")
def server(
    server_binary: Path, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[ServerProcess]:
    """One server shared by the tests that leave it running; it must drain and exit 0."""
    process = start_server(
        server_binary, tmp_path_factory.mktemp("server"), {**SERVER_LIMITS, "replica": REPLICA}
    )
    with drains(process):
        yield process


@pytest.fixture()
def own_server(server_binary: Path, tmp_path: Path) -> Iterator[ServerProcess]:
    """A server for one test that stops it itself; killed here if the test did not."""
    process = start_server(server_binary, tmp_path, {})
    try:
        yield process
    finally:
        process.stop()


@pytest.fixture(scope="session")
def channel(server: ServerProcess) -> Iterator[grpc.Channel]:
    chan = server.connect()
    try:
        yield chan
    finally:
        chan.close()


@pytest.fixture(scope="session")
def stub(channel: grpc.Channel, protos: SimpleNamespace) -> Any:
    """A rigless.v1.Retarget client stub on the shared server."""
    return protos.grpc.RetargetStub(channel)
