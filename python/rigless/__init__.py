"""rigless: skeleton-free pose transfer through a rigless server, from Python.

A binding of the C++ client library (upload-if-missing, order-preserving Draco, the frame
codec, retries, stream resume) with numpy in and out, plus core's file loading::

    import rigless

    source = rigless.load_motion("walk.glb", clip="Walk", frames=60)  # rest mesh + frames
    target = rigless.load_character("knight.glb")
    with rigless.LocalServer() as server:        # or rigless.Client("host:50051")
        client = rigless.Client(server.address)
        result = client.retarget(source, source.frames, target)    # 60 × N × 3 float32

Meshes: rigless.Mesh(vertices, faces) (float32 N×3, int M×3), load_mesh(path),
load_character(path) (rest mesh, skeleton, clips), load_motion(path, clip) (a source: a
character clip, a BVH file or a folder of posed frames). Calls: Client.retarget (an array),
Client.stream (an iterator of (index, vertices) while the server works), Client.transfer
(one pose), Client.skinning, Client.model_info, Client.health. Skinned output: fit_skin,
write_skinned. Errors: rigless.Error and its subclasses, carrying the server's ErrorDetail.

Uploads must go through this package (or the C++ client): the server names a mesh by the
hash of its Draco bytes and cannot tell whether their vertex order is the one the frames
use. Mesh.from_draco refuses bytes it cannot show to keep the order. docs/python.md.
"""

from ._rigless import (
    Character,
    Client,
    Clip,
    Mesh,
    ModelInfo,
    Motion,
    PartSkin,
    Skinning,
    Stream,
    __version__,
    describe,
    fit_skin,
    load_character,
    load_mesh,
    load_motion,
    write_animated_glb,
    write_skinned,
)
from . import errors
from .errors import (
    AuthenticationError,
    CancelledError,
    DeadlineExceededError,
    Error,
    FailedPreconditionError,
    FileNotFoundError,
    InternalError,
    InvalidArgumentError,
    NotFoundError,
    ResourceExhaustedError,
    UnavailableError,
)
from .server import LocalServer, find_binary

__all__ = [
    "__version__",
    # meshes and files
    "Mesh",
    "Character",
    "Clip",
    "Motion",
    "load_mesh",
    "load_character",
    "load_motion",
    "describe",
    # the service
    "Client",
    "Stream",
    "ModelInfo",
    "Skinning",
    "LocalServer",
    "find_binary",
    # skinned output
    "PartSkin",
    "fit_skin",
    "write_skinned",
    "write_animated_glb",
    # errors (rigless.errors lists them)
    *errors.__all__,
]
