"""Type stubs of rigless._rigless, the C++ half of the rigless package (python/_rigless.cc).

Import `rigless`, which re-exports everything here. Arrays: vertices float32 N×3, faces
int32 M×3, frames float32 F×N×3 (any numeric array is converted); results are new arrays,
properties of Mesh and Character read-only views.
"""

import os
from typing import Any, Callable, Iterable, Iterator, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

PathLike = Union[str, os.PathLike[str]]
FloatArray = npt.NDArray[np.float32]
IntArray = npt.NDArray[np.int32]
ArrayLike = npt.ArrayLike
MeshLike = Union["Mesh", "Character", "Motion", Tuple[ArrayLike, ArrayLike]]
Frames = Union[ArrayLike, Iterable[ArrayLike]]

class Mesh:
    """A rest mesh as the rigless service knows it.

    Built from vertices (float32 N×3) and triangles (integer M×3, counter-clockwise), it is
    Draco-encoded at once by the client library's order-preserving sequential encoder and
    named by the SHA-256 of those bytes (`id`). Build a Mesh once and pass it to every call.
    Frames you send must list vertices in exactly this order: meshes are only ever encoded
    here (see from_draco).
    """

    def __init__(
        self, vertices: ArrayLike, faces: ArrayLike, name: str = "mesh", draco_bits: int = 14
    ) -> None:
        """Encodes `vertices` (N×3) and `faces` (M×3) for upload; `name` appears in the
        server's messages; `draco_bits` (1..30) is the position quantisation."""
    @staticmethod
    def from_draco(
        data: bytes,
        name: str = "mesh",
        *,
        vertices: Optional[ArrayLike] = None,
        draco_bits: int = 14,
        trust_vertex_order: bool = False,
    ) -> "Mesh":
        """A Mesh from Draco bytes, refused (rigless.InvalidArgumentError, field 'data')
        unless this library encoded them, their decoded vertices match `vertices` row by
        row, or `trust_vertex_order=True`: a server cannot tell an upload's vertex order
        from its hash, and Debian's draco_encoder reorders vertices even at -cl 0."""
    @property
    def id(self) -> str:
        """Content id: lower-case hex SHA-256 of the Draco bytes."""
    @property
    def name(self) -> str:
        """The name in the server's messages."""
    @property
    def path(self) -> Optional[str]:
        """The file it was loaded from (load_mesh), else None."""
    @property
    def vertices(self) -> FloatArray:
        """N×3 float32 as given (read-only)."""
    @property
    def decoded_vertices(self) -> FloatArray:
        """N×3 float32 as the server decodes them (within the quantisation step)."""
    @property
    def faces(self) -> IntArray:
        """M×3 int32 triangles (read-only)."""
    @property
    def draco(self) -> bytes:
        """The upload bytes (order-preserving sequential Draco)."""
    @property
    def draco_bits(self) -> int: ...
    @property
    def num_vertices(self) -> int: ...
    @property
    def num_faces(self) -> int: ...
    @property
    def height(self) -> float:
        """Y extent: the unit of the service's error bounds."""

class Clip:
    """An animation clip of a Character."""

    @property
    def name(self) -> str: ...
    @property
    def start(self) -> float:
        """Time of the first key, seconds."""
    @property
    def duration(self) -> float:
        """Seconds from first to last key."""

class Motion:
    """A source animation: its rest mesh and its frames, as `rigless retarget --source`
    reads them."""

    @property
    def rest(self) -> Mesh:
        """The source's rest mesh (what the frames pose)."""
    @property
    def frames(self) -> FloatArray:
        """F×N×3 float32 posed source vertices, in the rest's vertex order (a new array)."""
    @property
    def fps(self) -> float:
        """Frames per second of `frames`."""
    @property
    def description(self) -> str: ...
    @property
    def clip(self) -> Optional[str]:
        """The clip's name for a character source, else None."""
    @property
    def character(self) -> Optional["Character"]:
        """The Character for a character source, else None."""
    def __len__(self) -> int: ...

class Character:
    """A skinned, animated character file as rigless loads it: every mesh merged into one
    rest mesh (seams merged, held props left out), its skeleton and its clips."""

    @property
    def name(self) -> str: ...
    @property
    def path(self) -> str: ...
    @property
    def vertices(self) -> FloatArray:
        """Rest vertices, N×3 float32 (the file's world space; +Y up for the shared assets)."""
    @property
    def faces(self) -> IntArray:
        """M×3 int32 triangles of the rest mesh."""
    @property
    def height(self) -> float: ...
    @property
    def mesh(self) -> Mesh:
        """The rest mesh encoded for upload (a Mesh named by the path; cached)."""
    @property
    def clips(self) -> list[Clip]:
        """The clips, in file order."""
    @property
    def clip_names(self) -> list[str]: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def parents(self) -> IntArray:
        """Parent joint per joint (-1: root)."""
    @property
    def weights(self) -> FloatArray:
        """N×J skinning weights of the file's own skeleton."""
    @property
    def report(self) -> dict[str, Any]:
        """What the loader kept, merged and dropped."""
    def clip(self, clip: Union[str, int]) -> Clip:
        """The Clip of that name or index (rigless.NotFoundError lists the names)."""
    def pose(self, clip: Union[str, int], time: float) -> FloatArray:
        """N×3 vertices of `clip` at `time` seconds of the file's clock."""
    def sample(
        self,
        clip: Union[str, int, None] = None,
        *,
        frames: Optional[int] = None,
        fps: Optional[float] = None,
        times: Optional[Sequence[float]] = None,
    ) -> Motion:
        """A Motion of `clip` (default the first), sampled as `rigless retarget` does:
        `frames` evenly over the clip, or with only `fps` (default 30) duration·fps + 1; or
        at `times` (seconds from the clip's first key)."""

class Skinning:
    """The server's predicted skinning of a mesh: per vertex, its top_k largest part
    weights. Unpacks as `weights, parts = client.skinning(mesh)`."""

    @property
    def weights(self) -> FloatArray:
        """N×top_k float32, rows sum to 1, largest first."""
    @property
    def parts(self) -> IntArray:
        """N×top_k int32 part ids in [0, num_parts)."""
    @property
    def dominant_part(self) -> IntArray:
        """N int32: the most weighted part of each vertex."""
    @property
    def num_parts(self) -> int: ...
    @property
    def top_k(self) -> int: ...
    @property
    def num_vertices(self) -> int: ...
    def __iter__(self) -> Iterator[npt.NDArray[Any]]: ...

class PartSkin:
    """The skinned representation of a retarget (fit_skin): one joint per used part at the
    part's centre, per-vertex joint influences, and per frame each joint's rotation and
    position, in the target's world space and units. A joint's pose at frame f maps a rest
    point p to R_f (p - joint_rest) + translations[f]."""

    @property
    def joint_names(self) -> list[str]:
        """Part names of the model (ModelConfig part_names), else part_<k>."""
    @property
    def joint_parts(self) -> IntArray:
        """Part id of each joint."""
    @property
    def joint_rest(self) -> FloatArray:
        """J×3 rest positions (part centres)."""
    @property
    def influences(self) -> int: ...
    @property
    def vertex_joints(self) -> IntArray:
        """N×influences joint indices, largest weight first."""
    @property
    def vertex_weights(self) -> FloatArray:
        """N×influences weights (rows sum to 1; unused slots 0)."""
    @property
    def rotations(self) -> FloatArray:
        """F×J×4 unit quaternions (w, x, y, z), sign-continuous over frames."""
    @property
    def translations(self) -> FloatArray:
        """F×J×3 joint positions per frame."""
    @property
    def joint_of_bone(self) -> list[int]:
        """Per bone of the target's own skeleton: the joint its pieces follow."""
    @property
    def fps(self) -> float: ...
    @property
    def num_frames(self) -> int: ...
    @property
    def num_joints(self) -> int: ...
    @property
    def max_error(self) -> float:
        """Largest distance of the skin's playback from the fitted frames, as a fraction of
        the target's height."""
    @property
    def worst_frame(self) -> int: ...
    @property
    def worst_vertex(self) -> int: ...
    def play(self, frame: int) -> FloatArray:
        """N×3 vertices the skin plays at `frame` (what a skinned file shows)."""

class ModelInfo:
    """What model and limits a server serves with."""

    @property
    def server_version(self) -> str: ...
    @property
    def weights_format(self) -> str: ...
    @property
    def weights_sha256(self) -> str: ...
    @property
    def config_json(self) -> str: ...
    @property
    def config(self) -> dict[str, Any]:
        """Every hyper-parameter of the model, as a dict."""
    @property
    def part_names(self) -> list[str]:
        """The model's part names (ModelConfig part_names), empty when it has none."""
    @property
    def num_parts(self) -> int: ...
    @property
    def proxy_face_budget(self) -> int: ...
    @property
    def replica(self) -> str: ...
    @property
    def limits(self) -> dict[str, int]:
        """max_vertices, max_faces, max_upload_bytes, max_frames_per_stream,
        max_concurrent_streams."""

class Stream:
    """A running retarget (Client.stream): iterate for (index, vertices) in order, each
    frame exactly once, while the server works. Leaving the loop early or cancel() stops
    it."""

    def __iter__(self) -> "Stream": ...
    def __next__(self) -> Tuple[int, FloatArray]: ...
    def poll(self, max_frames: Optional[int] = None) -> list[Tuple[int, FloatArray]]:
        """The answered frames ready now, without waiting (possibly none). Raises the
        stream's error once it failed and every frame before the failure was taken."""
    def cancel(self) -> None:
        """Stops the stream now; later iteration raises rigless.CancelledError."""
    def close(self) -> None:
        """cancel() and wait briefly for the call to end."""
    def __enter__(self) -> "Stream": ...
    def __exit__(self, *args: object) -> None: ...
    @property
    def frame_count(self) -> int: ...
    @property
    def frames_received(self) -> int:
        """Frames taken so far."""
    @property
    def running(self) -> bool:
        """True until the call has ended (or was cancelled)."""
    @property
    def done(self) -> bool:
        """The stream succeeded and every frame was taken (a failed one raises from poll()
        or iteration instead)."""
    @property
    def cancelled(self) -> bool: ...
    @property
    def stats(self) -> dict[str, Any]:
        """frames, resumes, reuploads, bytes_sent, bytes_received, replicas."""

class Client:
    """A connection to a rigless server (or a proxy in front of several): the C++ client
    library. Uploads only what the server lacks, retries NOT_FOUND / UNAVAILABLE /
    QUEUE_FULL with backoff, resumes broken streams; network calls release the GIL; errors
    are rigless.Error subclasses carrying the server's ErrorDetail."""

    def __init__(
        self,
        address: Optional[str] = None,
        token: Optional[str] = None,
        tls: Union[None, bool, dict[str, Any]] = None,
        *,
        timeout: float = 60.0,
        stream_timeout: float = 3600.0,
        max_attempts: int = 12,
        backoff: float = 0.05,
        max_backoff: float = 2.0,
        window: int = 4,
        frame_bits: int = 16,
        source_max_error_of_height: float = 0.0,
        output_max_error_of_height: float = 1e-4,
        own_connection: bool = False,
    ) -> None:
        """`address` host:port (default $RIGLESS_SERVER); `token` bearer token; `tls` None,
        True or a dict with 'ca', 'cert', 'key' (PEM text or paths) and 'server_name'."""
    @property
    def address(self) -> str: ...
    def health(self, timeout: float = 5.0) -> str:
        """'SERVING', 'NOT_SERVING', ...; rigless.UnavailableError when nothing answers."""
    def model_info(self) -> ModelInfo:
        """The server's model, part names and limits."""
    def upload(self, *meshes: MeshLike) -> int:
        """Uploads those of the meshes the server lacks; returns how many."""
    def transfer(
        self,
        source: MeshLike,
        pose: ArrayLike,
        target: MeshLike,
        *,
        analytic: bool = False,
        refine_iterations: int = 0,
    ) -> FloatArray:
        """One pose (N_source×3) → the target's vertices (N_target×3)."""
    def retarget(
        self,
        source: MeshLike,
        frames: Frames,
        target: MeshLike,
        *,
        frame_count: Optional[int] = None,
        analytic: bool = False,
        refine_iterations: int = 0,
        temporal_smoothing: float = 0.0,
        wire: str = "vertices",
        progress: Optional[Callable[[int, int], object]] = None,
    ) -> FloatArray:
        """An animation: F×N_target×3, the target posed like every source frame. `frames`:
        an F×N×3 array, a sequence of N×3 arrays or an iterable; `progress(done, total)`
        after every frame; `wire`: "vertices" or "part-transforms" (K part transforms per
        frame, posed here with the server's LBS); Ctrl-C cancels."""
    def stream(
        self,
        source: MeshLike,
        frames: Frames,
        target: MeshLike,
        *,
        frame_count: Optional[int] = None,
        analytic: bool = False,
        refine_iterations: int = 0,
        temporal_smoothing: float = 0.0,
        wire: str = "vertices",
        buffer: int = 16,
    ) -> Stream:
        """As retarget, returning at once with a Stream of (index, vertices)."""
    def skinning(self, mesh: MeshLike) -> Skinning:
        """The server's predicted skinning of `mesh`."""

def load_mesh(path: PathLike, draco_bits: int = 14) -> Mesh:
    """The rest mesh of a file: OBJ, PLY, OFF, STL in file order, or a character's merged
    rest mesh."""

def load_character(
    path: PathLike, *, drop_held_props: bool = True, held_prop_bones: Sequence[str] = ()
) -> Character:
    """A skinned, animated character: rest mesh, skeleton, clips."""

def load_motion(
    path: PathLike,
    clip: Union[str, int, None] = None,
    *,
    frames: Optional[int] = None,
    fps: Optional[float] = None,
    times: Optional[Sequence[float]] = None,
    rest: Optional[PathLike] = None,
) -> Motion:
    """A source Motion as `rigless retarget --source` reads it: a character file's clip, a
    BVH file (a body along its bones) or a folder of posed OBJ/PLY frames; `frames` / `fps`
    as --frames / --fps, or `times` (seconds) to sample at."""

def describe(path: PathLike) -> str:
    """What a file holds, in words (`rigless info FILE`)."""

def fit_skin(
    target: Union[Character, Mesh],
    skinning: Skinning,
    frames: ArrayLike,
    *,
    influences: int = 8,
    part_names: Optional[Sequence[str]] = None,
    fps: float = 30.0,
) -> PartSkin:
    """The skinned representation of retargeted frames (F×N×3 of `target`): per-part rigid
    transforms recovered with the top `influences` weights of `skinning`."""

def write_skinned(target: Union[Character, Mesh], skin: PartSkin, path: PathLike) -> dict[str, Any]:
    """Writes the target's own file with the skin and its animation (.glb, .gltf, .fbx,
    .dae)."""

def write_animated_glb(
    path: PathLike,
    mesh: MeshLike,
    frames: ArrayLike,
    *,
    fps: float = 30.0,
    name: Optional[str] = None,
    normals: bool = True,
) -> None:
    """A .glb of `mesh` with one morph target per frame."""
