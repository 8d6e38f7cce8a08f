# Headless import check (test harness only; Blender is no dependency of rigless):
#   blender -b --factory-startup --python-exit-code 1 --python scripts/blender-import-check.py -- FILE
import sys, numpy
if not hasattr(numpy, "bool"):
    numpy.bool = bool  # Debian's Blender 3.4 glTF importer vs numpy 1.24
import bpy
path = sys.argv[sys.argv.index("--") + 1]
bpy.ops.wm.read_factory_settings(use_empty=True)
if path.endswith((".glb", ".gltf")):
    bpy.ops.import_scene.gltf(filepath=path)
elif path.endswith(".fbx"):
    bpy.ops.import_scene.fbx(filepath=path)
elif path.endswith(".dae"):
    bpy.ops.wm.collada_import(filepath=path)
meshes = [o for o in bpy.data.objects if o.type == "MESH"]
arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
materials = {s.material.name for o in meshes for s in o.material_slots if s.material}
actions = [(a.name, [int(x) for x in a.frame_range]) for a in bpy.data.actions]
skinned = [o.name for o in meshes if any(m.type == "ARMATURE" for m in o.modifiers)]
bones = sum(len(a.data.bones) for a in arms)
print("RIGLESS_IMPORT meshes=%d skinned=%d armatures=%d bones=%d materials=%d actions=%s" %
      (len(meshes), len(skinned), len(arms), bones, len(materials), actions))
# Play: evaluated vertex positions change between two frames.
scene = bpy.context.scene
if skinned and actions:
    obj = bpy.data.objects[skinned[0]]
    def positions(frame):
        scene.frame_set(frame)
        dg = bpy.context.evaluated_depsgraph_get()
        return [tuple(v.co) for v in obj.evaluated_get(dg).to_mesh().vertices]
    a, b = actions[0][1]
    p0, p1 = positions(a), positions(b)
    moved = max(max(abs(x - y) for x, y in zip(u, v)) for u, v in zip(p0, p1))
    print("RIGLESS_PLAY moved=%.4f" % moved)
    if moved <= 0:
        sys.exit(1)
