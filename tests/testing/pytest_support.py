"""What the repository's pytest suites share (python/tests, tests/python, tests/blender,
tests/deploy): where the repository and the build tree are, and how a missing prerequisite
is reported. Each suite's conftest puts this folder on sys.path and imports from here."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Any, Iterator, NoReturn

import pytest

REPO = Path(__file__).resolve().parents[2]
CI = os.environ.get("CI") == "true"


def missing(message: str) -> NoReturn:
    """Skips the calling test; fails it under CI=true, where every prerequisite must be present
    (scripts/install-deps installs the tools, scripts/test builds the rest)."""
    if CI:
        pytest.fail(f"{message} (under CI=true)")
    pytest.skip(message)


def build_dir() -> Path:
    """$RIGLESS_BUILD_DIR (a relative path is taken from the repository root) or build/release."""
    path = Path(os.environ.get("RIGLESS_BUILD_DIR", "build/release"))
    return path if path.is_absolute() else REPO / path


@contextlib.contextmanager
def drains(process: Any, what: str = "rigless-server") -> Iterator[Any]:
    """Yields a started server `process` (anything with stop() -> exit status and log_text());
    at the end stops it with SIGTERM and asserts that it drained and exited 0, with the end
    of its log in the message."""
    try:
        yield process
    finally:
        code = process.stop()
    assert code == 0, f"{what} exited with {code} after SIGTERM:\n{process.log_text()[-4000:]}"
