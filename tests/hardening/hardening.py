"""Shared pieces of the hardening tests (resource bounds, slow clients, faults, security).

A plain module (conftest.py re-exports its fixtures), so that the tests import it by a name
no other folder's conftest can shadow.

Nothing is copied: the generated stubs, the server process and its start-up come from
tests/python/conftest.py, the meshes, Draco writer and frame helpers from
tests/python/test_wire_protocol.py, and the replica / HAProxy / `rigless_load` helpers from
tests/deploy/cluster.py. A missing binary or tool skips with a message saying how to get it;
under CI=true it fails instead (the convention of tests/python and tests/deploy).

RIGLESS_BUILD_DIR (default build/release) picks the build, so the same tests run against a
sanitizer build (scripts/test-sanitized-service does that for the load).
"""

from __future__ import annotations

import importlib.util
import os
import re
import sys
from pathlib import Path
from typing import Iterator

import pytest

HERE = Path(__file__).resolve().parent
TESTS = HERE.parent
CI = os.environ.get("CI") == "true"

sys.path.insert(0, str(TESTS / "deploy"))
sys.path.insert(0, str(TESTS / "python"))
sys.path.insert(0, str(TESTS / "testing"))  # pytest_support
import cluster as cl  # noqa: E402  (tests/deploy/cluster.py)


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


# tests/python/conftest.py under another name (two modules called conftest would collide).
wire_conftest = sys.modules.get("rigless_wire_conftest") or _load(
    "rigless_wire_conftest", TESTS / "python" / "conftest.py")
protos = wire_conftest.protos  # fixture: the generated rigless.v1 modules
server_binary = wire_conftest.server_binary  # fixture: the built rigless-server (or skip)

TEST_TIMEOUT_SECONDS = int(os.environ.get("RIGLESS_HARDENING_TEST_TIMEOUT", "240"))


def missing(message: str) -> None:
    """Skips the calling test (fails it under CI=true, where everything must be present)."""
    if CI:
        pytest.fail(f"{message} (under CI=true everything must be present)")
    pytest.skip(message)


def require_cluster_tools(need_haproxy: bool) -> None:
    problems = [p for p in cl.missing_prerequisites(need_prometheus=False)
                if need_haproxy or "haproxy" not in p]
    if problems:
        missing("these tests need: " + "; ".join(problems))


@pytest.fixture(autouse=True)
def hard_timeout() -> Iterator[None]:
    """Fails a test that runs past TEST_TIMEOUT_SECONDS (every wait has its own deadline too)."""
    with cl.alarm_after(TEST_TIMEOUT_SECONDS):
        yield


def vm_rss_bytes(pid: int) -> int:
    """VmRSS of a process (/proc/PID/status), in bytes; 0 once it has gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0
    m = re.search(r"^VmRSS:\s+(\d+)\s+kB", text, re.M)
    return int(m.group(1)) * 1024 if m else 0
