"""The exceptions of the rigless package.

Every error rigless raises is a :class:`rigless.Error`. Errors the server made carry its
``rigless.v1.ErrorDetail``: ``reason`` (a stable code such as ``INVALID_FRAME``,
``LIMIT_EXCEEDED``, ``MESH_NOT_FOUND``), ``field`` (the request field at fault, e.g.
``options.refine_iterations``), ``frame`` (the frame index of ``INVALID_FRAME`` and
``FRAME_OUT_OF_ORDER``), ``limit`` (the limit that was hit) and ``retry_after_ms``. Decide on
those attributes, never on the message text. Checks the package makes itself (wrong array
shapes, a frame with the wrong vertex count, foreign Draco bytes) fill ``field``, ``frame``
and ``mesh`` the same way, with ``reason`` None.

Each class also derives from the built-in exception a Python programmer would catch:
``InvalidArgumentError`` is a ``ValueError``, ``UnavailableError`` a ``ConnectionError``,
``DeadlineExceededError`` a ``TimeoutError``, ``FileNotFoundError`` the built-in
``FileNotFoundError``.
"""

from __future__ import annotations

import builtins
from typing import Any, Optional, Sequence

__all__ = [
    "Error",
    "InvalidArgumentError",
    "NotFoundError",
    "FileNotFoundError",
    "UnavailableError",
    "DeadlineExceededError",
    "ResourceExhaustedError",
    "AuthenticationError",
    "CancelledError",
    "FailedPreconditionError",
    "InternalError",
]


class Error(Exception):
    """An error of rigless (a server's refusal, a failed call, a bad input).

    Attributes:
        code: the status code name, e.g. ``"INVALID_ARGUMENT"``, ``"UNAVAILABLE"``.
        message: the whole message (names the mesh, frame, field and limit).
        reason: ``ErrorDetail.reason`` of a server error, else None.
        field: the request field or argument at fault, else None.
        frame: the frame index at fault, else None.
        limit: the limit that was hit (``LIMIT_EXCEEDED``), else None.
        mesh: the name of the mesh concerned, when the package knows it, else None.
        missing_mesh_ids: ``MESH_NOT_FOUND``: the ids the server lacks.
        retry_after_ms: the server's retry hint (already honoured by the client's retries).
        last_frame_index: streams: where the server would resume.
        server_detail: True when the server sent an ErrorDetail.
    """

    code: str
    message: str
    reason: Optional[str]
    field: Optional[str]
    frame: Optional[int]
    limit: Optional[int]
    mesh: Optional[str]
    missing_mesh_ids: Sequence[str]
    retry_after_ms: Optional[int]
    last_frame_index: Optional[int]
    server_detail: bool

    def __init__(
        self,
        message: str,
        *,
        code: str = "UNKNOWN",
        reason: Optional[str] = None,
        field: Optional[str] = None,
        frame: Optional[int] = None,
        limit: Optional[int] = None,
        mesh: Optional[str] = None,
        missing_mesh_ids: Sequence[str] = (),
        retry_after_ms: Optional[int] = None,
        last_frame_index: Optional[int] = None,
        server_detail: bool = False,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.code = code
        self.reason = reason
        self.field = field
        self.frame = frame
        self.limit = limit
        self.mesh = mesh
        self.missing_mesh_ids = tuple(missing_mesh_ids)
        self.retry_after_ms = retry_after_ms
        self.last_frame_index = last_frame_index
        self.server_detail = server_detail

    def __str__(self) -> str:
        return self.message

    def __repr__(self) -> str:
        extra = "".join(
            f", {name}={getattr(self, name)!r}"
            for name in ("reason", "field", "frame", "limit")
            if getattr(self, name) is not None
        )
        return f"{type(self).__name__}({self.message!r}, code={self.code!r}{extra})"


class InvalidArgumentError(Error, ValueError):
    """The request or an argument is not valid (``INVALID_ARGUMENT``, ``OUT_OF_RANGE``):
    a bad mesh or frame, an option out of range, a file that cannot be read."""


class NotFoundError(Error, LookupError):
    """Something named does not exist (``NOT_FOUND``): a clip, a mesh on the server."""


class FileNotFoundError(NotFoundError, builtins.FileNotFoundError):  # noqa: A001
    """A file rigless was asked to read does not exist."""


class UnavailableError(Error, ConnectionError):
    """The server cannot be reached, or is draining (``UNAVAILABLE``), after the client's
    retries."""


class DeadlineExceededError(Error, TimeoutError):
    """A call ran past its deadline (``DEADLINE_EXCEEDED``)."""


class ResourceExhaustedError(Error):
    """A limit was hit (``RESOURCE_EXHAUSTED``): ``limit`` says which value."""


class AuthenticationError(Error, PermissionError):
    """Missing or wrong bearer token or certificate (``UNAUTHENTICATED``,
    ``PERMISSION_DENIED``)."""


class CancelledError(Error):
    """The call was cancelled (by you: Stream.cancel(), Ctrl-C; or by the server)."""


class FailedPreconditionError(Error):
    """The request cannot be done in the present state (``FAILED_PRECONDITION``)."""


class InternalError(Error, RuntimeError):
    """A failure inside the server or the client (``INTERNAL``, ``UNKNOWN``, ...)."""


_BY_CODE = {
    "INVALID_ARGUMENT": InvalidArgumentError,
    "OUT_OF_RANGE": InvalidArgumentError,
    "NOT_FOUND": NotFoundError,
    "UNAVAILABLE": UnavailableError,
    "DEADLINE_EXCEEDED": DeadlineExceededError,
    "RESOURCE_EXHAUSTED": ResourceExhaustedError,
    "UNAUTHENTICATED": AuthenticationError,
    "PERMISSION_DENIED": AuthenticationError,
    "CANCELLED": CancelledError,
    "FAILED_PRECONDITION": FailedPreconditionError,
}


def _from_status(code: str, message: str, local: bool = False, **detail: Any) -> Error:
    """The exception for a status (called by the C++ module)."""
    cls = _BY_CODE.get(code, InternalError)
    if local and code == "NOT_FOUND" and detail.get("field") != "clip":
        cls = FileNotFoundError
    return cls(message, code=code, **detail)
