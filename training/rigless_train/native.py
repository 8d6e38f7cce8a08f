"""Finds and imports the C++ bindings (`rigless_native`, built from training/native/).

Search order: $RIGLESS_BUILD_DIR (scripts/test exports it), then <repo>/build/release, then
every other <repo>/build*/ and <repo>/build/*/ folder (most recently built module first).
The module lives at <build dir>/training/native/rigless_native*.so.
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path
from types import ModuleType
from typing import Optional

REPO = Path(__file__).resolve().parents[2]
BUILD_HINT = (
    "build it with `cmake --preset release && cmake --build --preset release "
    "--target rigless_native` (or point RIGLESS_BUILD_DIR at a build folder that has "
    "training/native/rigless_native*.so)"
)

_module: Optional[ModuleType] = None


def _candidate_dirs() -> list[Path]:
    dirs: list[Path] = []
    env = os.environ.get("RIGLESS_BUILD_DIR")
    if env:
        dirs.append(Path(env))
    dirs.append(REPO / "build" / "release")
    others = [p for p in REPO.glob("build*") if p.is_dir()]
    others += [p for p in (REPO / "build").glob("*") if p.is_dir()]
    found = []
    for d in others:
        libs = list((d / "training" / "native").glob("rigless_native*.so"))
        if libs:
            found.append((max(f.stat().st_mtime for f in libs), d))
    dirs += [d for _, d in sorted(found, key=lambda x: -x[0])]
    return dirs


def find_module_dir() -> Optional[Path]:
    """The folder holding rigless_native*.so, or None when no build has it."""
    for d in _candidate_dirs():
        native = d / "training" / "native"
        if list(native.glob("rigless_native*.so")):
            return native
    return None


def load() -> ModuleType:
    """Imports rigless_native; raises ImportError with build instructions when missing."""
    global _module
    if _module is not None:
        return _module
    folder = find_module_dir()
    if folder is None:
        searched = ", ".join(str(d) for d in _candidate_dirs()) or "(none)"
        raise ImportError(f"rigless_native module not found (searched {searched}); {BUILD_HINT}")
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))
    _module = importlib.import_module("rigless_native")
    return _module


def available() -> bool:
    try:
        load()
    except ImportError:
        return False
    return True
