"""A retarget as a job that advances in small steps, so Blender's UI stays live.

The operator's modal handler (or a script, or a test) calls step() until the job is
finished. Each step does a bounded amount of work on Blender's main thread: sampling a few
source frames, taking the frames the server has answered (rigless.Stream.poll, which never
waits), or building the result. The network work runs on the rigless client's own thread
with the GIL released. cancel() stops at once and leaves the target as it was.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import bpy
import numpy as np

from . import scene

# States, in order.
SAMPLING, CONNECTING, STREAMING, BUILDING, DONE, CANCELLED, FAILED = (
    "SAMPLING", "CONNECTING", "STREAMING", "BUILDING", "DONE", "CANCELLED", "FAILED",
)
# The CLI's rule: a skin further than this (of the height) from the stream is not written.
MAX_SKIN_ERROR = 1e-3


@dataclass
class Settings:
    """What the panel asks for (also what scripts and tests pass)."""

    target: str  # mesh object to pose
    source: str = ""  # mesh object, animated by an armature or shape keys (or anything)
    bvh_path: str = ""  # or a BVH file (then `source` is ignored)
    bvh_timing: str = "SCENE_RATE"  # or "FIT_RANGE": the whole file over the frame range
    frame_start: int = 1
    frame_end: int = 1
    output: str = "AUTO"  # "SKINNED", "SHAPE_KEYS" or AUTO (skinned where the fit holds)
    influences: int = 8
    address: str = ""  # host:port; empty with a local server
    token: str = ""
    analytic: bool = False
    refine_iterations: int = 0
    temporal_smoothing: float = 0.0
    sample_budget_s: float = 0.05  # main-thread time per step while sampling


@dataclass
class Result:
    output: str = ""  # "SKINNED" or "SHAPE_KEYS"
    frames: int = 0
    armature: str = ""
    skin_error: float = 0.0  # of the height
    seconds: float = 0.0
    notes: list = field(default_factory=list)


def _words(error: BaseException, address: str) -> str:
    """An error as the user reads it in Blender's report area."""
    import rigless

    if isinstance(error, rigless.UnavailableError):
        return (
            f"cannot reach the rigless server at {address} ({error.message.split(': ', 1)[-1]}). "
            "Is it running? Start one with `rigless serve`, or tick 'Start a local server'."
        )
    if isinstance(error, rigless.AuthenticationError):
        return f"the rigless server at {address} refused the token: {error.message}"
    if isinstance(error, rigless.Error):
        where = []
        if error.frame is not None:
            where.append(f"frame {error.frame}")
        if error.field:
            where.append(f"field {error.field}")
        if error.limit is not None:
            where.append(f"limit {error.limit}")
        suffix = f" ({', '.join(where)})" if where else ""
        return f"rigless: {error.message}{suffix}"
    return f"rigless: {type(error).__name__}: {error}"


class RetargetJob:
    """One retarget of `settings.source` (or a BVH) onto `settings.target`."""

    def __init__(self, settings: Settings, client_factory: Callable[[str], object]) -> None:
        self.settings = settings
        self.client_factory = client_factory
        self.state = SAMPLING
        self.message = "sampling the source"
        self.error = ""
        self.result = Result()
        self.started = time.monotonic()
        self._scene = bpy.context.scene
        self._frame_before = self._scene.frame_current
        self._next_frame = settings.frame_start
        self._source_frames: list = []
        self._source_rest: Optional[np.ndarray] = None
        self._source_faces: Optional[np.ndarray] = None
        self._source_name = settings.bvh_path or settings.source
        self._motion = None
        self._stream = None
        self._client = None
        self._results: Optional[np.ndarray] = None
        self._received = 0
        self.skin = None  # the rigless.PartSkin of a skinned result
        self.frames = None  # the service's result, F×N×3 in rigless axes
        self._target = scene.find_object(settings.target)
        try:
            self._check()
        except ValueError as error:
            self._fail(str(error))

    # -- progress -------------------------------------------------------------------------

    @property
    def frame_count(self) -> int:
        return self.settings.frame_end - self.settings.frame_start + 1

    @property
    def finished(self) -> bool:
        return self.state in (DONE, CANCELLED, FAILED)

    @property
    def progress(self) -> float:
        """0..1 over sampling (first third) and streaming (the rest)."""
        n = max(self.frame_count, 1)
        if self.state == SAMPLING:
            return len(self._source_frames) / n / 3
        if self.state in (CONNECTING, STREAMING):
            return 1 / 3 + 2 / 3 * self._received / n
        return 1.0

    # -- the work -------------------------------------------------------------------------

    def _check(self) -> None:
        s = self.settings
        if self._target is None or self._target.type != "MESH":
            raise ValueError(f"the target '{s.target}' is not a mesh object")
        if s.frame_end < s.frame_start:
            raise ValueError(f"the frame range {s.frame_start}..{s.frame_end} is empty")
        if s.output not in ("AUTO", "SKINNED", "SHAPE_KEYS"):
            raise ValueError(f"unknown output '{s.output}'")
        if not s.bvh_path:
            source = scene.find_object(s.source)
            if source is None or source.type != "MESH":
                raise ValueError(f"the source '{s.source}' is not a mesh object (or give a BVH file)")
            if source == self._target:
                raise ValueError("the source and the target are the same object")

    def step(self) -> str:
        """Advances the job by a bounded amount of work; returns the state."""
        if self.finished:
            return self.state
        try:
            if self.state == SAMPLING:
                self._sample()
            elif self.state == CONNECTING:
                self._connect()
            elif self.state == STREAMING:
                self._take()
            elif self.state == BUILDING:
                self._build()
        except Exception as error:  # noqa: BLE001 - every failure becomes a report
            self._fail(_words(error, self.settings.address))
        return self.state

    def run(self) -> str:
        """Steps until finished (blocking: scripts and the operator's execute())."""
        while not self.finished:
            self.step()
            if self.state == STREAMING:
                time.sleep(0.002)
        return self.state

    def cancel(self) -> None:
        if self.finished:
            return
        if self._stream is not None:
            self._stream.cancel()
            self._stream = None
        self._restore_frame()
        self.state = CANCELLED
        self.message = f"cancelled after {self._received} of {self.frame_count} frames; the target is unchanged"

    def _fail(self, message: str) -> None:
        if self._stream is not None:
            self._stream.cancel()
            self._stream = None
        self._restore_frame()
        self.state = FAILED
        self.error = message
        self.message = message

    def _restore_frame(self) -> None:
        if self._scene.frame_current != self._frame_before:
            self._scene.frame_set(self._frame_before)

    def _sample(self) -> None:
        import rigless

        s = self.settings
        if s.bvh_path:
            count = self.frame_count
            if s.bvh_timing == "FIT_RANGE":
                motion = rigless.load_motion(bpy.path.abspath(s.bvh_path), frames=count)
            else:
                fps = self._scene.render.fps / self._scene.render.fps_base
                motion = rigless.load_motion(
                    bpy.path.abspath(s.bvh_path), times=[f / fps for f in range(count)], fps=fps
                )
            self._motion = motion
            self._source_frames = list(motion.frames)
            self.state = CONNECTING
            self.message = f"connecting to {s.address}"
            return
        source = scene.find_object(s.source)
        if source is None:
            raise ValueError(f"the source '{s.source}' is gone")
        if self._source_rest is None:
            self._source_rest = scene.to_rigless(scene.rest_vertices(source))
            self._source_faces = scene.mesh_faces(source.data)
        deadline = time.monotonic() + s.sample_budget_s
        while self._next_frame <= s.frame_end and time.monotonic() < deadline:
            self._scene.frame_set(self._next_frame)
            posed = scene.evaluated_vertices(source, bpy.context.evaluated_depsgraph_get())
            if len(posed) != len(self._source_rest):
                raise ValueError(
                    f"the source '{s.source}' has {len(posed)} vertices at frame {self._next_frame} "
                    f"but {len(self._source_rest)} in its mesh: a modifier changes its topology "
                    "(turn off subdivision and the like)"
                )
            self._source_frames.append(scene.to_rigless(posed))
            self._next_frame += 1
        self.message = f"sampling the source: frame {len(self._source_frames)} of {self.frame_count}"
        if self._next_frame > s.frame_end:
            self._restore_frame()
            self.state = CONNECTING
            self.message = f"connecting to {s.address}"

    def _connect(self) -> None:
        import rigless

        s = self.settings
        self._client = self.client_factory(s.address)
        status = self._client.health(timeout=3.0)
        if status != "SERVING":
            raise rigless.UnavailableError(
                f"health says {status}", code="UNAVAILABLE"
            )
        target_rest = scene.to_rigless(scene.rest_vertices(self._target))
        self._target_mesh = rigless.Mesh(
            target_rest, scene.mesh_faces(self._target.data), self._target.name
        )
        if self._motion is not None:
            source = self._motion.rest
        else:
            source = rigless.Mesh(self._source_rest, self._source_faces, self._source_name)
        frames = np.stack(self._source_frames)
        self._results = np.empty((len(frames), self._target_mesh.num_vertices, 3), dtype=np.float32)
        self._stream = self._client.stream(
            source,
            frames,
            self._target_mesh,
            analytic=s.analytic,
            refine_iterations=s.refine_iterations,
            temporal_smoothing=s.temporal_smoothing,
            buffer=8,
        )
        self.state = STREAMING
        self.message = f"retargeting: 0 of {self.frame_count} frames"

    def _take(self) -> None:
        for index, vertices in self._stream.poll():
            self._results[index] = vertices
            self._received = index + 1
        self.message = f"retargeting: {self._received} of {self.frame_count} frames"
        if self._stream.done:
            self._stream = None
            self.state = BUILDING
            self.message = "building the result"

    def _build(self) -> None:
        import rigless

        s = self.settings
        target = self._target
        output = s.output
        skin = None
        if output in ("AUTO", "SKINNED"):
            skinning = self._client.skinning(self._target_mesh)
            skin = rigless.fit_skin(
                self._target_mesh,
                skinning,
                self._results,
                influences=s.influences,
                part_names=self._client.model_info().part_names,
                fps=self._scene.render.fps / self._scene.render.fps_base,
            )
            self.result.skin_error = skin.max_error
            if skin.max_error > MAX_SKIN_ERROR:
                if output == "SKINNED":
                    raise ValueError(
                        f"the result is not a skin of rigid parts (frame {skin.worst_frame}, vertex "
                        f"{skin.worst_vertex} is {skin.max_error:.2g} of the height away from any skin, "
                        f"limit {MAX_SKIN_ERROR}): choose shape keys"
                    )
                self.result.notes.append(
                    f"written as shape keys: a skin would be {skin.max_error:.2g} of the height off"
                )
                output = "SHAPE_KEYS"
            else:
                output = "SKINNED"
        scene.clear_results(target)
        world = scene.to_blender(self._results.reshape(-1, 3)).reshape(self._results.shape)
        if output == "SKINNED":
            height = scene.height_of(scene.rest_vertices(target))
            armature = scene.write_armature(target, skin, s.frame_start, max(height * 0.06, 1e-3))
            self.result.armature = armature.name
        else:
            scene.write_shape_keys(target, world, s.frame_start)
        self.skin = skin if output == "SKINNED" else None
        self.frames = self._results
        self.result.output = output
        self.result.frames = len(self._results)
        self.result.seconds = time.monotonic() - self.started
        self.state = DONE
        kind = (
            f"an armature of {skin.num_joints} part bones and an action"
            if output == "SKINNED"
            else "one shape key per frame"
        )
        self.message = (
            f"retargeted {self.result.frames} frames onto '{target.name}' as {kind} "
            f"in {self.result.seconds:.1f} s"
        )
