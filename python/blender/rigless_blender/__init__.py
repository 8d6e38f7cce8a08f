"""rigless for Blender: retarget an animation onto any character through a rigless server.

The panel (3D View > Sidebar > rigless) takes a server (an address, or "start a local
server": `rigless serve` on this machine), a source (a mesh animated by an armature, by
shape keys or anything else that deforms it, or a BVH file), a frame range and a target mesh.
Retarget lands the motion on the target as an armature with one bone per predicted part,
vertex groups and an action (the skinned representation, when a skin reproduces the
service's result) or as one shape key per frame. Progress shows in the status bar; Esc or
Cancel stops it and leaves the target unchanged; errors are reported in words.

Needs the `rigless` Python package (`cmake --install` of rigless puts it into Debian's
python3, which Debian's Blender runs). docs/blender.md.
"""

bl_info = {
    "name": "rigless",
    "author": "rigless",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "3D View > Sidebar > rigless",
    "description": "Skeleton-free pose transfer: retarget an animation onto any character",
    "category": "Animation",
    "doc_url": "https://example.invalid/rigless/docs/blender.md",
}

import atexit  # noqa: E402
from typing import Optional  # noqa: E402

import bpy  # noqa: E402
from bpy.props import (  # noqa: E402
    BoolProperty,
    EnumProperty,
    FloatProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

from . import job as job_module  # noqa: E402

# The local server the add-on started (one per Blender session), and the running job.
_local_server = None
_running_job: Optional[job_module.RetargetJob] = None
last_job: Optional[job_module.RetargetJob] = None  # the last one that ended (scripts, tests)


def _import_rigless():
    try:
        import rigless
    except ImportError as error:
        raise RuntimeError(
            "the rigless Python package is not installed for Blender's Python "
            f"({error}); install rigless with `cmake --install` (docs/blender.md)"
        ) from error
    return rigless


def local_server_address() -> str:
    """Starts `rigless serve` on this machine once per session; returns its address."""
    global _local_server
    rigless = _import_rigless()
    if _local_server is None or not _local_server.running:
        _local_server = rigless.LocalServer()
    return _local_server.address


def stop_local_server() -> None:
    global _local_server
    if _local_server is not None:
        _local_server.stop()
        _local_server = None


atexit.register(stop_local_server)


def _is_mesh(_self, obj) -> bool:
    return obj.type == "MESH"


class RiglessSettings(bpy.types.PropertyGroup):
    server_mode: EnumProperty(
        name="Server",
        items=[
            ("ADDRESS", "Address", "A rigless server (or proxy) at host:port"),
            ("LOCAL", "Start a local server", "Run `rigless serve` on this machine"),
        ],
        default="ADDRESS",
    )
    address: StringProperty(name="Address", default="127.0.0.1:50051",
                            description="host:port of a rigless server")
    token: StringProperty(name="Token", subtype="PASSWORD", default="",
                          description="Bearer token, if the server wants one")
    source_kind: EnumProperty(
        name="Source",
        items=[
            ("OBJECT", "Animated mesh", "A mesh animated by an armature, shape keys or modifiers"),
            ("BVH", "BVH file", "Motion capture: a body along the BVH's bones"),
        ],
        default="OBJECT",
    )
    source: PointerProperty(name="Source mesh", type=bpy.types.Object, poll=_is_mesh)
    bvh_path: StringProperty(name="BVH file", subtype="FILE_PATH", default="")
    bvh_timing: EnumProperty(
        name="BVH timing",
        items=[
            ("SCENE_RATE", "Scene rate", "The BVH plays at the scene's frame rate from its first frame"),
            ("FIT_RANGE", "Fit range", "The whole BVH spread over the frame range"),
        ],
        default="SCENE_RATE",
    )
    use_scene_range: BoolProperty(name="Scene frame range", default=True)
    frame_start: IntProperty(name="Start", default=1, min=0)
    frame_end: IntProperty(name="End", default=60, min=0)
    target: PointerProperty(name="Target mesh", type=bpy.types.Object, poll=_is_mesh)
    output: EnumProperty(
        name="Result",
        items=[
            ("AUTO", "Auto", "An armature where a skin reproduces the result, else shape keys"),
            ("SKINNED", "Armature", "One bone per part, vertex groups and an action"),
            ("SHAPE_KEYS", "Shape keys", "One shape key per frame"),
        ],
        default="AUTO",
    )
    influences: EnumProperty(
        name="Influences",
        items=[("8", "8", "Eight bones per vertex"), ("4", "4", "Four bones per vertex")],
        default="8",
    )
    refine_iterations: IntProperty(name="Refine", default=0, min=0, max=50,
                                   description="Edge-length refinement iterations on the target")
    temporal_smoothing: FloatProperty(name="Smoothing", default=0.0, min=0.0, max=0.95)
    # Feedback (read-only in the panel).
    status: StringProperty(name="Status", default="")
    progress: FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0, subtype="FACTOR")
    running: BoolProperty(default=False)
    cancel_requested: BoolProperty(default=False)


def settings_from(context) -> job_module.Settings:
    """The job's settings from the scene's panel values (address resolved)."""
    p = context.scene.rigless
    scene = context.scene
    start, end = (scene.frame_start, scene.frame_end) if p.use_scene_range else (p.frame_start, p.frame_end)
    address = local_server_address() if p.server_mode == "LOCAL" else p.address.strip()
    return job_module.Settings(
        target=p.target.name if p.target else "",
        source=p.source.name if (p.source and p.source_kind == "OBJECT") else "",
        bvh_path=p.bvh_path if p.source_kind == "BVH" else "",
        bvh_timing=p.bvh_timing,
        frame_start=start,
        frame_end=end,
        output=p.output,
        influences=int(p.influences),
        address=address,
        token=p.token,
        refine_iterations=p.refine_iterations,
        temporal_smoothing=p.temporal_smoothing,
    )


def make_client(settings: job_module.Settings):
    rigless = _import_rigless()

    def factory(address: str):
        if not address:
            raise rigless.InvalidArgumentError("no server address", code="INVALID_ARGUMENT", field="address")
        return rigless.Client(address, token=settings.token or None)

    return factory


class RIGLESS_OT_retarget(bpy.types.Operator):
    """Retarget the source's animation onto the target through the rigless server"""

    bl_idname = "rigless.retarget"
    bl_label = "Retarget"
    bl_options = {"REGISTER", "UNDO"}

    _timer = None
    _job: Optional[job_module.RetargetJob] = None

    @classmethod
    def poll(cls, context):
        p = context.scene.rigless
        return not p.running and p.target is not None

    def _start(self, context) -> Optional[job_module.RetargetJob]:
        global _running_job
        p = context.scene.rigless
        try:
            settings = settings_from(context)
            job = job_module.RetargetJob(settings, make_client(settings))
        except Exception as error:  # noqa: BLE001
            self._finish(context, None, str(error))
            return None
        p.running, p.cancel_requested, p.progress = True, False, 0.0
        _running_job = job
        return job

    def execute(self, context):
        """Blocking: scripts and headless Blender."""
        job = self._start(context)
        if job is None:
            return {"CANCELLED"}
        job.run()
        return self._finish(context, job)

    def invoke(self, context, event):
        job = self._start(context)
        if job is None:
            return {"CANCELLED"}
        self._job = job
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.05, window=context.window)
        wm.progress_begin(0, 1000)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        job = self._job
        p = context.scene.rigless
        if event.type == "ESC" or p.cancel_requested:
            job.cancel()
        elif event.type == "TIMER":
            job.step()
        else:
            return {"PASS_THROUGH"}
        p.progress = job.progress
        p.status = job.message
        context.window_manager.progress_update(int(job.progress * 1000))
        if context.workspace is not None:
            context.workspace.status_text_set(f"rigless: {job.message}  (Esc: cancel)")
        for area in context.screen.areas if context.screen else []:
            if area.type == "VIEW_3D":
                area.tag_redraw()
        if not job.finished:
            return {"RUNNING_MODAL"}
        context.window_manager.event_timer_remove(self._timer)
        context.window_manager.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        return self._finish(context, job)

    def _finish(self, context, job, error: str = ""):
        global _running_job, last_job
        _running_job = None
        last_job = job
        p = context.scene.rigless
        p.running = p.cancel_requested = False
        if job is None or job.state == job_module.FAILED:
            message = error or job.error
            p.status = message
            self.report({"ERROR"}, message)
            return {"CANCELLED"}
        p.status = job.message
        p.progress = job.progress
        if job.state == job_module.CANCELLED:
            self.report({"WARNING"}, job.message)
            return {"CANCELLED"}
        for note in job.result.notes:
            self.report({"INFO"}, note)
        self.report({"INFO"}, job.message)
        return {"FINISHED"}


class RIGLESS_OT_cancel(bpy.types.Operator):
    """Stop the running retarget (the target is left as it was)"""

    bl_idname = "rigless.cancel"
    bl_label = "Cancel"

    @classmethod
    def poll(cls, context):
        return context.scene.rigless.running

    def execute(self, context):
        context.scene.rigless.cancel_requested = True
        return {"FINISHED"}


class RIGLESS_OT_stop_local_server(bpy.types.Operator):
    """Stop the rigless server this add-on started"""

    bl_idname = "rigless.stop_local_server"
    bl_label = "Stop local server"

    @classmethod
    def poll(cls, context):
        return _local_server is not None and _local_server.running

    def execute(self, context):
        stop_local_server()
        return {"FINISHED"}


class RIGLESS_PT_panel(bpy.types.Panel):
    bl_label = "rigless"
    bl_idname = "RIGLESS_PT_panel"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "rigless"

    def draw(self, context):
        p = context.scene.rigless
        layout = self.layout
        box = layout.box()
        box.prop(p, "server_mode", text="")
        if p.server_mode == "ADDRESS":
            box.prop(p, "address")
            box.prop(p, "token")
        elif _local_server is not None and _local_server.running:
            row = box.row()
            row.label(text=f"serving on {_local_server.address}")
            row.operator("rigless.stop_local_server", text="", icon="X")
        box = layout.box()
        box.prop(p, "source_kind", expand=True)
        if p.source_kind == "OBJECT":
            box.prop(p, "source")
        else:
            box.prop(p, "bvh_path")
            box.prop(p, "bvh_timing")
        box.prop(p, "use_scene_range")
        if not p.use_scene_range:
            row = box.row(align=True)
            row.prop(p, "frame_start")
            row.prop(p, "frame_end")
        box = layout.box()
        box.prop(p, "target")
        box.prop(p, "output")
        if p.output != "SHAPE_KEYS":
            box.prop(p, "influences")
        row = box.row(align=True)
        row.prop(p, "refine_iterations")
        row.prop(p, "temporal_smoothing")
        if p.running:
            layout.prop(p, "progress", text=p.status or "working", slider=True)
            layout.operator("rigless.cancel", icon="CANCEL")
        else:
            layout.operator("rigless.retarget", icon="ARMATURE_DATA")
            if p.status:
                layout.label(text=p.status)


CLASSES = (
    RiglessSettings,
    RIGLESS_OT_retarget,
    RIGLESS_OT_cancel,
    RIGLESS_OT_stop_local_server,
    RIGLESS_PT_panel,
)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.rigless = PointerProperty(type=RiglessSettings)


def unregister():
    if _running_job is not None:
        _running_job.cancel()
    stop_local_server()
    del bpy.types.Scene.rigless
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
