"""Fixtures of the Blender tests (run inside Blender by tests/blender/run.py).

The rigless package comes from the build tree ($RIGLESS_BUILD_DIR/python, default
build/release/python) unless RIGLESS_TEST_INSTALLED=1 (then as installed). The add-on is
installed from the zip the build made, as a user installs it from Blender's preferences, when
the launcher gave Blender a throw-away user folder (BLENDER_USER_SCRIPTS); otherwise it is
loaded from the source folder. The server is `rigless serve` with the shipped model.
Scenes are built in bpy directly (Debian's Blender 3.4 glTF importer fails with Debian's
numpy 1.24): characters are loaded with rigless.load_character and become meshes (the
source's clip as shape keys), converted from rigless' +Y up to Blender's +Z up.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Iterator

import bpy
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "testing"))
from pytest_support import REPO, build_dir, missing  # noqa: E402

SOURCE_FILE = "zeroad-units/biped_clip_library.glb"
SOURCE_CLIP = "walk_relax_m"
TARGET_FILE = "kaykit-adventurers/Knight.glb"
FRAMES = 6  # scene frames 1..6


@pytest.fixture(scope="session")
def rigless() -> ModuleType:
    if os.environ.get("RIGLESS_TEST_INSTALLED") != "1":
        package = build_dir() / "python"
        if (package / "rigless" / "__init__.py").is_file():
            sys.path.insert(0, str(package))
    try:
        return importlib.import_module("rigless")
    except ImportError as error:
        missing(f"cannot import rigless in Blender ({error}): build or install it")
        raise


@pytest.fixture(scope="session")
def addon(rigless: ModuleType) -> ModuleType:
    """The add-on, enabled: installed from its zip when Blender has a throw-away user folder."""
    zip_path = build_dir() / "python" / "rigless_blender.zip"
    if os.environ.get("BLENDER_USER_SCRIPTS"):
        if not zip_path.is_file():
            missing(f"{zip_path} not built (cmake --build --preset release --target rigless_blender_addon)")
        result = bpy.ops.preferences.addon_install(filepath=str(zip_path), overwrite=True)
        assert result == {"FINISHED"}, result
        assert bpy.ops.preferences.addon_enable(module="rigless_blender") == {"FINISHED"}
        module = importlib.import_module("rigless_blender")
        assert Path(module.__file__).is_relative_to(os.environ["BLENDER_USER_SCRIPTS"]), module.__file__
    else:
        sys.path.insert(0, str(REPO / "python" / "blender"))
        module = importlib.import_module("rigless_blender")
        module.register()
    return module


@pytest.fixture(scope="session")
def shared() -> Path:
    root = Path(os.environ.get("RIGLESS_SHARED", REPO.parent / "shared"))
    if not (root / "assets").is_dir():
        missing(f"shared assets not found at {root / 'assets'} (set RIGLESS_SHARED)")
    return root / "assets"


@pytest.fixture(scope="session")
def cli() -> Path:
    binary = build_dir() / "tools" / "rigless" / "rigless"
    if not binary.is_file():
        missing(f"{binary} not built")
    return binary


@pytest.fixture(scope="session")
def server(rigless: ModuleType, cli: Path) -> Iterator[object]:
    """`rigless serve` with the shipped model (the picture in docs/blender.md is its work)."""
    process = rigless.LocalServer(binary=cli, threads=2, flags={"replica": "blender-tests"})
    try:
        yield process
    finally:
        assert process.stop() == 0, process.log_text()


def to_blender(points: np.ndarray) -> np.ndarray:
    """rigless +Y up -> Blender +Z up: (x, y, z) -> (x, -z, y)."""
    return np.stack([points[..., 0], -points[..., 2], points[..., 1]], axis=-1).astype(np.float32)


def to_rigless(points: np.ndarray) -> np.ndarray:
    return np.stack([points[..., 0], points[..., 2], -points[..., 1]], axis=-1).astype(np.float32)


def clean_scene() -> None:
    for collection in (bpy.data.objects, bpy.data.meshes, bpy.data.armatures, bpy.data.actions,
                       bpy.data.materials, bpy.data.cameras, bpy.data.lights, bpy.data.shape_keys):
        for block in list(collection):
            try:
                collection.remove(block)
            except (TypeError, RuntimeError, AttributeError):
                pass
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.frame_set(1)


def add_mesh(name: str, vertices: np.ndarray, faces: np.ndarray) -> bpy.types.Object:
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    mesh.loops.add(len(faces) * 3)
    mesh.loops.foreach_set("vertex_index", np.ascontiguousarray(faces, dtype=np.int32).ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * len(faces), 3, dtype=np.int32))
    mesh.polygons.foreach_set("loop_total", np.full(len(faces), 3, dtype=np.int32))
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def add_shape_key_animation(obj: bpy.types.Object, frames: np.ndarray, first: int = 1) -> None:
    """Frame `first + f` shows frames[f] exactly (one key on at a time)."""
    obj.shape_key_add(name="Basis", from_mix=False)
    for f, frame in enumerate(frames):
        key = obj.shape_key_add(name=f"pose_{f}", from_mix=False)
        key.data.foreach_set("co", np.ascontiguousarray(frame, dtype=np.float32).ravel())
        for at, value in ((first + f - 1, 0.0), (first + f, 1.0), (first + f + 1, 0.0)):
            key.value = value
            key.keyframe_insert("value", frame=at)
        for fcurve in obj.data.shape_keys.animation_data.action.fcurves:
            for point in fcurve.keyframe_points:
                point.interpolation = "CONSTANT"


@pytest.fixture()
def scene_pair(rigless: ModuleType, shared: Path) -> tuple:
    """A fresh scene: the source clip as a shape-key animated mesh (frames 1..FRAMES) and the
    target character's rest mesh, both built from rigless' own loading."""
    clean_scene()
    source = rigless.load_motion(shared / SOURCE_FILE, SOURCE_CLIP, frames=FRAMES)
    target = rigless.load_character(shared / TARGET_FILE)
    source_obj = add_mesh("walker", to_blender(source.rest.vertices), source.rest.faces)
    add_shape_key_animation(source_obj, to_blender(source.frames))
    target_obj = add_mesh("knight", to_blender(target.vertices), target.faces)
    return source_obj, target_obj, source, target


def evaluated(obj: bpy.types.Object, frame: int) -> np.ndarray:
    """World-space evaluated vertices at `frame`, in rigless axes."""
    bpy.context.scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(depsgraph)
    mesh = ev.to_mesh()
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    m = np.array(ev.matrix_world, dtype=np.float64)
    world = co.reshape(-1, 3).astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    return to_rigless(world)


def cli_frames(cli: Path, server: object, source: list, target: Path, out: Path) -> np.ndarray:
    """`rigless retarget --server ... --out DIR/`: the CLI's vertex stream, in rigless axes."""
    command = [str(cli), "retarget", "--server", server.address, *map(str, source), "--target",
               str(target), "--out", f"{out}/"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    frames = []
    for path in sorted(out.glob("frame_*.obj")):
        rows = [line.split()[1:4] for line in path.read_text().splitlines() if line.startswith("v ")]
        frames.append(np.asarray(rows, dtype=np.float32))
    return np.stack(frames)
