"""Blender data in and out of the rigless service (no UI here; job.py drives it).

Coordinates: Blender is +Z up; rigless (and glTF, and the model's training data) is +Y up, so
every position crosses with a rotation of 90° about X: rigless (x, y, z) = Blender
(x, z, -y), and back Blender (x, y, z) = rigless (x, -z, y). A signed permutation: floats
cross exactly. Everything is in world space: the source is read as the scene shows it, the
target's rest is its mesh placed by its object transform, and results land back on it.
"""

from __future__ import annotations

from typing import Optional, Sequence

import bpy
import numpy as np

# rigless (Y up) from Blender (Z up), and its inverse (the transpose).
TO_RIGLESS = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=np.float64)
TO_BLENDER = TO_RIGLESS.T

RESULT_PREFIX = "rigless_"  # names of shape keys and actions this add-on writes
ARMATURE_TAG = "rigless_target"  # custom property of an armature object made for a target
MODIFIER_NAME = "rigless"


def to_rigless(points: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray((points @ TO_RIGLESS.T).astype(np.float32))


def to_blender(points: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray((points @ TO_BLENDER.T).astype(np.float32))


def _apply(matrix: "object", points: np.ndarray) -> np.ndarray:
    m = np.array(matrix, dtype=np.float64)
    return points @ m[:3, :3].T + m[:3, 3]


def mesh_faces(mesh: bpy.types.Mesh) -> np.ndarray:
    """Triangles of a mesh (its polygons fan-triangulated by Blender), int32 M×3."""
    mesh.calc_loop_triangles()
    faces = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
    mesh.loop_triangles.foreach_get("vertices", faces)
    return faces.reshape(-1, 3)


def rest_vertices(obj: bpy.types.Object) -> np.ndarray:
    """The object's mesh without modifiers or shape-key blending (its basis), world space,
    Blender axes, float64 N×3."""
    mesh = obj.data
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    keys = mesh.shape_keys
    if keys is not None and keys.reference_key is not None:
        keys.reference_key.data.foreach_get("co", co)
    else:
        mesh.vertices.foreach_get("co", co)
    return _apply(obj.matrix_world, co.reshape(-1, 3).astype(np.float64))


def evaluated_vertices(obj: bpy.types.Object, depsgraph: bpy.types.Depsgraph) -> np.ndarray:
    """The object as the scene shows it now (modifiers, shape keys, armature), world space,
    Blender axes, float64 N×3."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", co)
    finally:
        evaluated.to_mesh_clear()
    return _apply(evaluated.matrix_world, co.reshape(-1, 3).astype(np.float64))


def height_of(points: np.ndarray) -> float:
    """rigless' height (the Y extent in rigless axes) is Blender's Z extent."""
    return float(points[:, 2].max() - points[:, 2].min()) if len(points) else 0.0


# ---------------------------------------------------------------------------------------
# Results


def clear_results(target: bpy.types.Object) -> None:
    """Removes what an earlier retarget wrote onto `target`: its armature, modifier, vertex
    groups, shape keys and actions."""
    for modifier in list(target.modifiers):
        if modifier.name == MODIFIER_NAME:
            target.modifiers.remove(modifier)
    for obj in list(bpy.data.objects):
        if obj.type == "ARMATURE" and obj.get(ARMATURE_TAG) == target.name:
            names = {bone.name for bone in obj.data.bones}
            for group in list(target.vertex_groups):
                if group.name in names:
                    target.vertex_groups.remove(group)
            action = obj.animation_data.action if obj.animation_data else None
            data = obj.data
            bpy.data.objects.remove(obj)
            bpy.data.armatures.remove(data)
            if action is not None and action.users == 0:
                bpy.data.actions.remove(action)
    keys = target.data.shape_keys
    if keys is not None:
        for block in list(keys.key_blocks):
            if block.name.startswith(RESULT_PREFIX):
                target.shape_key_remove(block)
        if keys.animation_data and keys.animation_data.action:
            action = keys.animation_data.action
            if action.name.startswith(RESULT_PREFIX):
                keys.animation_data.action = None
                if action.users == 0:
                    bpy.data.actions.remove(action)
        if len(keys.key_blocks) == 1 and keys.key_blocks[0].name == "Basis":
            target.shape_key_clear()


def _set_keys(fcurve: bpy.types.FCurve, frames: np.ndarray, values: np.ndarray, interpolation: int) -> None:
    fcurve.keyframe_points.add(len(frames))
    co = np.empty(2 * len(frames), dtype=np.float32)
    co[0::2] = frames
    co[1::2] = values
    fcurve.keyframe_points.foreach_set("co", co)
    fcurve.keyframe_points.foreach_set("interpolation", [interpolation] * len(frames))
    fcurve.update()


LINEAR = 1  # bpy's enum index of 'LINEAR' in Keyframe.interpolation ('CONSTANT' is 0)
CONSTANT = 0


def write_shape_keys(target: bpy.types.Object, frames: np.ndarray, first_frame: int) -> None:
    """One shape key per frame (rigless_0001, ...), keyed so that exactly key f is on at
    scene frame first_frame + f. `frames`: F×N×3 world space, Blender axes."""
    inverse = np.linalg.inv(np.array(target.matrix_world, dtype=np.float64))
    if target.data.shape_keys is None:
        target.shape_key_add(name="Basis", from_mix=False)
    keys = target.data.shape_keys
    keys.use_relative = True
    action = bpy.data.actions.new(f"{RESULT_PREFIX}{target.name}_shapes")
    keys.animation_data_create()
    keys.animation_data.action = action
    for f, world in enumerate(frames):
        name = f"{RESULT_PREFIX}{first_frame + f:04d}"
        block = target.shape_key_add(name=name, from_mix=False)
        local = _apply(inverse, world.astype(np.float64)).astype(np.float32)
        block.data.foreach_set("co", local.ravel())
        fcurve = action.fcurves.new(data_path=f'key_blocks["{name}"].value')
        frame = first_frame + f
        times = [frame - 1, frame, frame + 1]
        _set_keys(fcurve, np.array(times, dtype=np.float32), np.array([0, 1, 0], dtype=np.float32), CONSTANT)


def _quaternion_multiply_vectors(rotations: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """(w, B^T v) for quaternions (w, v) (…×4) in rigless axes: the same rotation seen in a
    frame whose axes are the columns of `basis` (Blender axes -> bone axes)."""
    out = np.empty_like(rotations)
    out[..., 0] = rotations[..., 0]
    out[..., 1:] = rotations[..., 1:] @ (TO_BLENDER.T @ basis)  # row vectors: v' = B^T A v
    return out


def write_armature(
    target: bpy.types.Object, skin: "object", first_frame: int, bone_length: float
) -> bpy.types.Object:
    """An armature with one bone per part of `skin` (rigless.PartSkin fitted on the
    target's world-space rest in rigless axes), vertex groups on the target, an Armature
    modifier and an action of the per-frame part transforms. Returns the armature object."""
    context = bpy.context
    data = bpy.data.armatures.new(f"{target.name}_rigless")
    armature = bpy.data.objects.new(f"{target.name}_rigless", data)
    armature[ARMATURE_TAG] = target.name
    armature.show_in_front = True
    collection = target.users_collection[0] if target.users_collection else context.scene.collection
    collection.objects.link(armature)

    heads = to_blender(np.asarray(skin.joint_rest, dtype=np.float64))
    names = list(skin.joint_names)
    previous_active = context.view_layer.objects.active
    previous_mode = context.object.mode if context.object else "OBJECT"
    if previous_mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    context.view_layer.objects.active = armature
    bpy.ops.object.mode_set(mode="EDIT")
    for name, head in zip(names, heads):
        bone = data.edit_bones.new(name)
        bone.head = head
        bone.tail = head + np.array([0.0, 0.0, bone_length], dtype=np.float32)
    bpy.ops.object.mode_set(mode="OBJECT")
    context.view_layer.objects.active = previous_active

    # Vertex groups: the skin's influences (weight 0 slots left out).
    joints = np.asarray(skin.vertex_joints)
    weights = np.asarray(skin.vertex_weights)
    groups = [target.vertex_groups.new(name=name) for name in names]
    for j, group in enumerate(groups):
        rows, slots = np.nonzero((joints == j) & (weights > 0))
        for row, slot in zip(rows.tolist(), slots.tolist()):
            group.add([row], float(weights[row, slot]), "REPLACE")
    for modifier in target.modifiers:
        if modifier.type == "ARMATURE" and modifier.name != MODIFIER_NAME and modifier.show_viewport:
            modifier.show_viewport = modifier.show_render = False  # the old rig would stack
    modifier = target.modifiers.new(MODIFIER_NAME, "ARMATURE")
    modifier.object = armature
    modifier.use_vertex_groups = True
    modifier.use_deform_preserve_volume = False  # linear blend skinning, as the service

    # Pose: bone j's deform must map rest p to R (p - C) + t (rigless axes). With the bone's
    # rest matrix M = T(C) B (Blender axes), matrix_basis = B^T T(t - C) R B.
    rotations = np.asarray(skin.rotations, dtype=np.float64)  # F×J×4, rigless axes
    translations = to_blender(np.asarray(skin.translations, dtype=np.float64).reshape(-1, 3))
    translations = translations.reshape(skin.num_frames, skin.num_joints, 3).astype(np.float64)
    action = bpy.data.actions.new(f"{RESULT_PREFIX}{target.name}")
    armature.animation_data_create()
    armature.animation_data.action = action
    times = np.arange(first_frame, first_frame + skin.num_frames, dtype=np.float32)
    for j, name in enumerate(names):
        bone = data.bones[name]
        rest = np.array(bone.matrix_local, dtype=np.float64)
        basis, centre = rest[:3, :3], rest[:3, 3]
        pose_bone = armature.pose.bones[name]
        pose_bone.rotation_mode = "QUATERNION"
        location = (translations[:, j, :] - centre) @ basis  # B^T (t - C), row vectors
        quaternion = _quaternion_multiply_vectors(rotations[:, j, :], basis)
        path = f'pose.bones["{name}"]'
        for axis in range(3):
            fc = action.fcurves.new(data_path=f"{path}.location", index=axis, action_group=name)
            _set_keys(fc, times, location[:, axis], LINEAR)
        for axis in range(4):
            fc = action.fcurves.new(data_path=f"{path}.rotation_quaternion", index=axis, action_group=name)
            _set_keys(fc, times, quaternion[:, axis], LINEAR)
    return armature


def frame_range_text(first: int, last: int) -> str:
    return f"{first}..{last}" if first != last else str(first)


def find_object(name: Optional[str]) -> Optional[bpy.types.Object]:
    return bpy.data.objects.get(name) if name else None


def mesh_objects(names: Sequence[str]) -> list:
    return [bpy.data.objects[n] for n in names if n in bpy.data.objects]
