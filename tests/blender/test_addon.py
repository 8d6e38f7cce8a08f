"""The Blender add-on in Debian's Blender, headless, against a real local rigless server.

A shared clip (0 A.D.'s biped 'walk_relax_m') on a shape-key animated mesh is retargeted onto
a shared character (KayKit's Knight); the evaluated vertices must be the CLI's output for the
same files. Also: an armature-driven source, a BVH source, Cancel, a server that is down,
and a Cycles render of the result (docs/blender.md shows it).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from types import ModuleType

import bpy
import numpy as np
import pytest

from conftest import (
    FRAMES,
    REPO,
    SOURCE_CLIP,
    SOURCE_FILE,
    TARGET_FILE,
    add_mesh,
    add_shape_key_animation,
    clean_scene,
    cli_frames,
    evaluated,
    to_blender,
    to_rigless,
)

TOLERANCE = 1e-4  # of the target's height, against the CLI


def configure(addon: ModuleType, source: str, target: str, address: str, **values: object) -> object:
    p = bpy.context.scene.rigless
    p.server_mode = "ADDRESS"
    p.address = address
    p.source_kind = "OBJECT"
    p.source = bpy.data.objects[source] if source else None
    p.target = bpy.data.objects[target]
    p.use_scene_range = True
    p.output = "AUTO"
    for name, value in values.items():
        setattr(p, name, value)
    return p


def test_the_addon_installs_from_its_zip_and_registers_its_panel(addon: ModuleType, rigless: ModuleType) -> None:
    assert addon.bl_info["blender"] <= bpy.app.version
    assert hasattr(bpy.types, "RIGLESS_PT_panel") and hasattr(bpy.types.Scene, "rigless")
    assert bpy.ops.rigless.retarget.idname() == "RIGLESS_OT_retarget"
    print(f"rigless {rigless.__version__} from {Path(rigless.__file__).parent}; add-on from {Path(addon.__file__).parent}")


def retarget_beside_the_cli(
    addon: ModuleType, server: object, scene_pair: tuple, cli: Path, shared: Path, tmp_path: Path,
    output: str,
) -> list:
    """Retargets the pair's files with the CLI, then the pair's Blender objects with the add-on's
    operator (`output`: its output setting); returns the CLI's frames to compare with."""
    source_obj, target_obj, _, _ = scene_pair
    expected = cli_frames(
        cli, server, ["--source", shared / SOURCE_FILE, "--clip", SOURCE_CLIP, "--frames", FRAMES],
        shared / TARGET_FILE, tmp_path / "cli",
    )
    configure(addon, source_obj.name, target_obj.name, server.address, output=output)
    start = time.monotonic()
    assert bpy.ops.rigless.retarget() == {"FINISHED"}, bpy.context.scene.rigless.status
    print(f"{output}: {FRAMES} frames in {time.monotonic() - start:.2f} s")
    return expected


def test_shape_key_source_onto_a_character_matches_the_cli(
    addon: ModuleType, server: object, scene_pair: tuple, cli: Path, shared: Path, tmp_path: Path
) -> None:
    _, target_obj, _, target = scene_pair
    expected = retarget_beside_the_cli(addon, server, scene_pair, cli, shared, tmp_path, "SHAPE_KEYS")
    height = target.height
    worst = 0.0
    for f in range(FRAMES):
        got = evaluated(target_obj, 1 + f)
        error = np.abs(got - expected[f]).max() / height
        assert error <= TOLERANCE, (f, error)
        worst = max(worst, error)
    print(f"shape keys: within {worst:.1e} of the height of the CLI's output")
    # The motion is there and the rest is untouched at the end of the range.
    assert np.abs(expected[3] - target.vertices).max() > 0.01 * height
    assert bpy.context.scene.rigless.status.startswith("retargeted 6 frames onto 'knight' as one shape key")


def test_skinned_result_is_an_armature_that_plays_the_cli_result(
    addon: ModuleType, rigless: ModuleType, server: object, scene_pair: tuple, cli: Path, shared: Path,
    tmp_path: Path
) -> None:
    source_obj, target_obj, _, target = scene_pair
    expected = retarget_beside_the_cli(addon, server, scene_pair, cli, shared, tmp_path, "AUTO")
    job = addon.last_job
    assert job.result.output == "SKINNED" and job.result.skin_error < 1e-3
    print(f"skin: {skin_bones_message(job)}")
    armature = bpy.data.objects[job.result.armature]
    bones = [bone.name for bone in armature.data.bones]
    # One bone per used part, named after the model's part slots (ModelConfig part_names;
    # "part_<k>" for a model without them), a suffix added where the asset has the name.
    slots = rigless.Client(server.address).model_info().part_names or []
    prefixes = tuple(slots) or ("part_",)
    assert bones and all(name.startswith(prefixes) for name in bones), (bones, slots)
    assert {g.name for g in target_obj.vertex_groups} == set(bones)
    assert target_obj.modifiers["rigless"].object == armature
    action = armature.animation_data.action
    assert tuple(action.frame_range) == (1.0, float(FRAMES))

    height = target.height
    client = rigless.Client(server.address)
    skin = job.skin
    worst_play = worst_cli = 0.0
    for f in range(FRAMES):
        got = evaluated(target_obj, 1 + f)
        # What the skin plays in C++ (what the CLI's skinned .glb shows) ...
        worst_play = max(worst_play, np.abs(got - skin.play(f)).max() / height)
        assert worst_play <= TOLERANCE, f
        # ... which is the CLI's vertex stream within the skin's fit.
        worst_cli = max(worst_cli, np.abs(got - expected[f]).max() / height)
        assert worst_cli <= job.result.skin_error + TOLERANCE, f
    print(f"skinned: within {worst_play:.1e} of the height of the skin's playback, {worst_cli:.1e} of the CLI's output")
    assert client.health() == "SERVING"

    # Retargeting again replaces the result instead of stacking a second rig.
    assert bpy.ops.rigless.retarget() == {"FINISHED"}
    assert len([o for o in bpy.data.objects if o.type == "ARMATURE"]) == 1
    assert len([m for m in target_obj.modifiers if m.type == "ARMATURE"]) == 1

    # Frame 3: the walker's stride is widest there (and the Knight's: its feet 0.14 of its height apart).
    render_picture(target_obj, source_obj, frame=3)


def skin_bones_message(job: object) -> str:
    return f"{job.skin.num_joints} bones, playback within {job.result.skin_error:.2g} of the height of the stream"


def render_picture(target_obj: bpy.types.Object, source_obj: bpy.types.Object, frame: int) -> None:
    """Cycles on the CPU (headless Blender has no GL context for Workbench): the source on
    the left, the retargeted Knight on the right, seen from 40° off their front (a walk's
    stride is along the view axis of a front view); checks the Knight's pixels sit where its
    evaluated mesh projects."""
    from bpy_extras.object_utils import world_to_camera_view

    scene = bpy.context.scene
    scene.frame_set(frame)

    yaw = np.radians(-40.0)  # the camera turned from looking along +Y towards the characters' right
    right = np.array([np.cos(yaw), np.sin(yaw), 0.0])  # the picture's x axis in the world
    look = np.array([-np.sin(yaw), np.cos(yaw), 0.0])

    def bounds(obj: bpy.types.Object) -> tuple:
        """(min, max) of the evaluated mesh along the picture's x, the view axis and up."""
        points = to_blender(evaluated(obj, frame)) @ np.stack([right, look, [0, 0, 1]]).T
        return points.min(axis=0), points.max(axis=0)

    # The walker beside the Knight, to its left in the picture (for the picture only: after
    # the retarget).
    (t_lo, t_hi), (s_lo, s_hi) = bounds(target_obj), bounds(source_obj)
    shift = t_lo[0] - s_hi[0] - 0.25 * (t_hi[2] - t_lo[2])
    source_obj.location = tuple(np.array(source_obj.location) + shift * right)
    (s_lo, s_hi) = bounds(source_obj)
    lo, hi = np.minimum(t_lo, s_lo), np.maximum(t_hi, s_hi)
    for obj, colour in ((target_obj, (0.95, 0.3, 0.05, 1)), (source_obj, (0.5, 0.53, 0.58, 1))):
        material = bpy.data.materials.new(f"{obj.name}_colour")
        material.use_nodes = True
        material.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = colour
        obj.data.materials.clear()
        obj.data.materials.append(material)
    width_px, height_px = 480, 320
    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(camera)
    camera.data.type = "ORTHO"
    camera.data.ortho_scale = 1.1 * max(hi[0] - lo[0], (hi[2] - lo[2]) * width_px / height_px)
    centre = (lo + hi) / 2  # in (right, look, up)
    camera.location = tuple(centre[0] * right + (lo[1] - 10.0) * look + [0, 0, centre[2]])
    camera.rotation_euler = (np.pi / 2, 0.0, yaw)  # looking along `look`, `right` to the right
    scene.camera = camera
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy = 2.5
    sun.rotation_euler = (0.9, 0.2, -0.5)
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("world") if scene.world is None else scene.world
    scene.world = world
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.8, 0.82, 0.85, 1)
    render = scene.render
    render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 16
    scene.cycles.use_denoising = False
    render.resolution_x, render.resolution_y, render.resolution_percentage = width_px, height_px, 100
    scene.view_settings.view_transform = "Standard"
    render.film_transparent = True
    render.image_settings.file_format = "PNG"
    render.image_settings.color_mode = "RGBA"
    out = Path(os.environ.get("RIGLESS_BLENDER_PICTURE", REPO / "build" / "blender-retarget.png"))
    out.parent.mkdir(parents=True, exist_ok=True)
    render.filepath = str(out)
    start = time.monotonic()
    bpy.ops.render.render(write_still=True)
    print(f"render: {time.monotonic() - start:.1f} s -> {out}")

    image = bpy.data.images.load(str(out))
    width, height = image.size
    pixels = np.array(image.pixels[:], dtype=np.float32).reshape(height, width, 4)[::-1]  # top row first
    bpy.data.images.remove(image)
    alpha = pixels[..., 3] > 0.5
    orange = alpha & (pixels[..., 0] > pixels[..., 2] + 0.15) & (pixels[..., 0] > pixels[..., 1] + 0.05)
    grey = alpha & ~orange
    # Where the Knight's evaluated vertices land in the picture.
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ev = target_obj.evaluated_get(depsgraph)
    mesh = ev.to_mesh()
    corners = [world_to_camera_view(scene, camera, ev.matrix_world @ v.co) for v in mesh.vertices]
    ev.to_mesh_clear()
    xs = np.array([c.x for c in corners]) * width
    ys = (1 - np.array([c.y for c in corners])) * height
    box = (xs.min(), ys.min(), xs.max(), ys.max())
    rows, cols = np.nonzero(orange)
    assert len(rows) > 0.02 * width * height, "the Knight is not in the picture"
    inside = (cols >= box[0] - 2) & (cols <= box[2] + 2) & (rows >= box[1] - 2) & (rows <= box[3] + 2)
    assert inside.mean() > 0.99, (inside.mean(), box)
    # It fills its projected box (the shape, not a speck), and the walker stands to its left.
    assert len(rows) > 0.3 * (box[2] - box[0]) * (box[3] - box[1])
    grey_cols = np.nonzero(grey)[1]
    assert len(grey_cols) > 0 and np.median(grey_cols) < box[0]


def test_armature_driven_source(addon: ModuleType, rigless: ModuleType, server: object, shared: Path) -> None:
    """A mesh deformed by an armature (a two-bone bending tube) as the source."""
    clean_scene()
    scene = bpy.context.scene
    # The tube: rings along Z, 1.8 high; the lower bone holds z < 0.9, the upper the rest.
    segments, rings, radius, height = 12, 19, 0.12, 1.8
    angles = 2 * np.pi * np.arange(segments) / segments
    zs = np.linspace(0, height, rings)
    vertices = np.array([(radius * np.cos(a), radius * np.sin(a), z) for z in zs for a in angles])
    faces = []
    for r in range(rings - 1):
        for s in range(segments):
            a, b = r * segments + s, r * segments + (s + 1) % segments
            faces += [(a, b, b + segments), (a, b + segments, a + segments)]
    tube = add_mesh("tube", vertices, np.array(faces))
    data = bpy.data.armatures.new("rig")
    rig = bpy.data.objects.new("rig", data)
    scene.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    lower, upper = data.edit_bones.new("lower"), data.edit_bones.new("upper")
    lower.head, lower.tail = (0, 0, 0), (0, 0, 0.9)
    upper.head, upper.tail = (0, 0, 0.9), (0, 0, 1.8)
    upper.parent = lower
    bpy.ops.object.mode_set(mode="OBJECT")
    for name, side in (("lower", vertices[:, 2] < 0.9), ("upper", vertices[:, 2] >= 0.9)):
        group = tube.vertex_groups.new(name=name)
        group.add(np.nonzero(side)[0].tolist(), 1.0, "REPLACE")
    modifier = tube.modifiers.new("Armature", "ARMATURE")
    modifier.object = rig
    bend = rig.pose.bones["upper"]
    bend.rotation_mode = "XYZ"
    for frame, angle in ((1, 0.0), (FRAMES, 1.2)):
        bend.rotation_euler = (angle, 0, 0)
        bend.keyframe_insert("rotation_euler", frame=frame)
    target = rigless.load_character(shared / TARGET_FILE)
    knight = add_mesh("knight", to_blender(target.vertices), target.faces)
    configure(addon, "tube", "knight", server.address, output="SHAPE_KEYS")
    assert bpy.ops.rigless.retarget() == {"FINISHED"}, scene.rigless.status

    # The same through the package: the tube's evaluated frames, sent by the test itself.
    frames = np.stack([evaluated(tube, 1 + f) for f in range(FRAMES)])
    assert np.abs(frames[-1] - frames[0]).max() > 0.3  # it did bend
    rest = rigless.Mesh(to_rigless(vertices), addon.scene.mesh_faces(tube.data), "tube")
    expected = rigless.Client(server.address).retarget(rest, frames, target)
    errors = [np.abs(evaluated(knight, 1 + f) - expected[f]).max() / target.height for f in range(FRAMES)]
    assert max(errors) <= TOLERANCE, errors
    print(f"armature source: within {max(errors):.1e} of the height of the package's result")


def test_bvh_source_matches_the_cli(
    addon: ModuleType, rigless: ModuleType, server: object, shared: Path, cli: Path, tmp_path: Path
) -> None:
    clean_scene()
    target = rigless.load_character(shared / TARGET_FILE)
    add_mesh("knight", to_blender(target.vertices), target.faces)
    bvh = shared / "mocap-bvh/01_01.bvh"
    configure(addon, "", "knight", server.address, output="SHAPE_KEYS", source_kind="BVH",
              bvh_path=str(bvh), bvh_timing="FIT_RANGE")
    bpy.context.scene.frame_end = 4
    assert bpy.ops.rigless.retarget() == {"FINISHED"}, bpy.context.scene.rigless.status
    expected = cli_frames(cli, server, ["--source", bvh, "--frames", 4], shared / TARGET_FILE, tmp_path / "cli")
    knight = bpy.data.objects["knight"]
    errors = [np.abs(evaluated(knight, 1 + f) - expected[f]).max() / target.height for f in range(4)]
    assert max(errors) <= TOLERANCE, errors
    print(f"BVH: within {max(errors):.1e} of the height of the CLI's output")


def test_cancel_stops_the_stream_and_leaves_the_target_unchanged(
    addon: ModuleType, rigless: ModuleType, server: object, shared: Path
) -> None:
    clean_scene()
    source = rigless.load_motion(shared / SOURCE_FILE, SOURCE_CLIP, frames=120)
    target = rigless.load_character(shared / TARGET_FILE)
    walker = add_mesh("walker", to_blender(source.rest.vertices), source.rest.faces)
    add_shape_key_animation(walker, to_blender(source.frames))
    knight = add_mesh("knight", to_blender(target.vertices), target.faces)
    scene = bpy.context.scene
    scene.frame_end = 120
    scene.frame_set(7)
    settings = addon.job.Settings(target="knight", source="walker", frame_start=1, frame_end=120,
                                  address=server.address)
    job = addon.job.RetargetJob(settings, addon.make_client(settings))
    deadline = time.monotonic() + 60
    while job._received == 0 and not job.finished and time.monotonic() < deadline:
        job.step()
        time.sleep(0.001)
    assert job.state == addon.job.STREAMING and 0 < job._received < 120
    job.cancel()
    assert job.state == addon.job.CANCELLED and "the target is unchanged" in job.message
    assert job.step() == addon.job.CANCELLED
    assert not knight.modifiers and not knight.vertex_groups and knight.data.shape_keys is None
    assert not [o for o in bpy.data.objects if o.type == "ARMATURE"]
    assert scene.frame_current == 7  # sampling moved the playhead; it is put back
    # The server saw the stream cancelled, and serves on.
    deadline = time.monotonic() + 10
    while '"code":"CANCELLED"' not in server.log_text() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert '"code":"CANCELLED"' in server.log_text()
    assert rigless.Client(server.address).health() == "SERVING"

    # The panel's Cancel button asks the modal operator to stop (it checks every tick).
    scene.rigless.running = True
    assert bpy.ops.rigless.cancel() == {"FINISHED"} and scene.rigless.cancel_requested
    scene.rigless.running = scene.rigless.cancel_requested = False


def test_a_server_that_is_down_is_reported_in_words(addon: ModuleType, scene_pair: tuple) -> None:
    source_obj, target_obj, _, _ = scene_pair
    configure(addon, source_obj.name, target_obj.name, "127.0.0.1:1")
    start = time.monotonic()
    # An operator's ERROR report reaches a calling script as a RuntimeError (and the UI's
    # report area as the same words).
    with pytest.raises(RuntimeError, match="cannot reach the rigless server at 127.0.0.1:1"):
        bpy.ops.rigless.retarget()
    status = bpy.context.scene.rigless.status
    assert status.startswith("cannot reach the rigless server at 127.0.0.1:1"), status
    assert "rigless serve" in status and "Start a local server" in status
    assert time.monotonic() - start < 15
    assert not target_obj.modifiers and target_obj.data.shape_keys is None
    assert not bpy.context.scene.rigless.running
