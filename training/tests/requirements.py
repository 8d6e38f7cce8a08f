"""What a test needs from outside the repo: the built native module and ../shared.

Missing either skips the test with a message saying how to get it, except under CI
(CI=true), where it is a failure: CI installs and builds everything and has ../shared.
"""

from __future__ import annotations

import os
import types
from pathlib import Path

import pytest

from rigless_train import native
from rigless_train.data import shared_dir

CI = os.environ.get("CI") == "true"


def _missing(message: str) -> None:
    if CI:
        pytest.fail(f"{message} under CI")
    pytest.skip(message)


def require_native() -> types.ModuleType:
    """The rigless_native module."""
    if not native.available():
        _missing(f"rigless_native not built; {native.BUILD_HINT}")
    return native.load()


def require_shared(relative: str = "assets") -> Path:
    """shared_dir() / relative, which must exist (a file or a folder)."""
    path = shared_dir() / relative
    if not path.exists():
        _missing(f"shared data {path} missing (set RIGLESS_SHARED)")
    return path
