"""Fixtures of the rigless package's tests: the package, the shared assets, a real server.

The package is imported from the build tree ($RIGLESS_BUILD_DIR/python, default
build/release/python) when it is built there, else as installed. Shared assets come from
$RIGLESS_SHARED or ../shared. The server is `rigless serve` (the build's binary) with the
tiny test model, through rigless.LocalServer. Whatever is missing skips the tests with a
message saying how to get it, and fails them under CI=true.

Run: CI=true /usr/bin/python3 -m pytest -q python/tests (from the repository root).
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path
from types import ModuleType
from typing import Iterator

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "testing"))
from pytest_support import REPO, build_dir, drains, missing  # noqa: E402

TINY_MODEL = REPO / "models" / "tiny" / "model.safetensors"
# The server's limits in these tests (GetModelInfo reports them; one test hits the first).
MAX_FRAMES_PER_STREAM = 300


def import_rigless() -> ModuleType:
    package = build_dir() / "python"
    if (package / "rigless" / "__init__.py").is_file() and str(package) not in sys.path:
        sys.path.insert(0, str(package))
    try:
        return importlib.import_module("rigless")
    except ImportError as error:
        missing(
            f"cannot import rigless ({error}); build it with `cmake --build --preset release "
            f"--target rigless_python` or install it with `cmake --install`"
        )
        raise


@pytest.fixture(scope="session")
def rigless() -> ModuleType:
    return import_rigless()


@pytest.fixture(scope="session")
def shared() -> Path:
    """The shared assets folder (../shared/assets or $RIGLESS_SHARED/assets)."""
    root = Path(os.environ.get("RIGLESS_SHARED", REPO.parent / "shared"))
    assets = root / "assets"
    if not assets.is_dir():
        missing(f"shared assets not found at {assets} (set RIGLESS_SHARED)")
    return assets


@pytest.fixture(scope="session")
def cli() -> Path:
    binary = build_dir() / "tools" / "rigless" / "rigless"
    if not binary.is_file():
        missing(f"{binary} not built (cmake --build --preset release --target rigless)")
    return binary


@pytest.fixture(scope="session")
def server(rigless: ModuleType, cli: Path) -> Iterator[object]:
    """One `rigless serve` with the tiny model for the session; it must drain and exit 0."""
    process = rigless.LocalServer(
        TINY_MODEL,
        binary=cli,
        threads=2,
        flags={"max-frames-per-stream": MAX_FRAMES_PER_STREAM, "replica": "pytest"},
    )
    with drains(process, "rigless serve"):
        yield process


@pytest.fixture(scope="session")
def client(rigless: ModuleType, server: object) -> object:
    return rigless.Client(server.address)  # type: ignore[attr-defined]


@pytest.fixture(scope="session")
def source(rigless: ModuleType, shared: Path) -> object:
    """A shared clip: 0 A.D.'s biped clip library, clip 'walk_relax_m', 8 frames (430 vertices)."""
    return rigless.load_motion(shared / "zeroad-units/biped_clip_library.glb", "walk_relax_m", frames=8)


@pytest.fixture(scope="session")
def target(rigless: ModuleType, shared: Path) -> object:
    """A shared character: Kenney's character-male-a (444 vertices after merging)."""
    return rigless.load_character(shared / "kenney-mini-characters/character-male-a.glb")
