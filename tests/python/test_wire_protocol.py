"""rigless.v1 on the wire, against the real C++ server, from a client written from the spec.

Everything a client needs is built here in Python from the documents rather than taken
from the C++ code: the upload bytes (a minimal Draco writer), the SHA-256 mesh ids, the
frame codec of core/codec/frame_codec.h, the rich error details in the
`grpc-status-details-bin` trailer, and raw calls to the health and reflection services.
If this file and the server agree, the protocol is what proto/rigless/v1/rigless.proto and
frame_codec.h say it is, not merely what client/client.cc happens to do.

Run: CI=true /usr/bin/python3 -m pytest -q tests/python (from the repository root).
"""

from __future__ import annotations

import enum
import hashlib
import json
import signal
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any, Iterable, Iterator, Optional

import grpc
import numpy as np
import pytest

if TYPE_CHECKING:  # only for annotations: the fixtures hand the objects over
    from conftest import ServerProcess

RPC_TIMEOUT = 60.0  # seconds; generous: a call that hangs fails instead of blocking the run
UPLOAD_CHUNK_BYTES = 1024  # small, so every test mesh is uploaded in several chunks

# ---------------------------------------------------------------------------------------
# Meshes


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh as the protocol carries it: positions and faces, nothing else."""

    vertices: np.ndarray  # N×3 float32
    faces: np.ndarray  # F×3 int32, outward (counter-clockwise) winding


def tube(radius: float, height: float, segments: int, rings: int, bulge: float = 0.0) -> Mesh:
    """A closed cylinder along y, centred on the origin, with fan-triangulated caps.

    Tall and jointless, so bending its upper half (bend_upper_half) is an unambiguous
    "pose" of a limb. `bulge` widens the middle (radius × (1 + bulge) at y = 0) so that a
    target is not merely a scaled copy of the source.
    """
    angles = 2 * np.pi * np.arange(segments) / segments
    ys = np.linspace(-height / 2, height / 2, rings)
    r = radius * (1 + bulge * np.cos(np.pi * ys / height))
    ring_xyz = np.stack(
        [
            np.outer(r, np.cos(angles)),
            np.repeat(ys[:, None], segments, axis=1),
            np.outer(r, np.sin(angles)),
        ],
        axis=-1,
    ).reshape(-1, 3)
    bottom, top = len(ring_xyz), len(ring_xyz) + 1
    vertices = np.vstack([ring_xyz, [[0, -height / 2, 0], [0, height / 2, 0]]])

    faces = []
    for j in range(rings - 1):
        for s in range(segments):
            a, b = j * segments + s, j * segments + (s + 1) % segments
            c, d = a + segments, b + segments
            faces += [(a, c, b), (b, c, d)]
    last = (rings - 1) * segments
    for s in range(segments):
        s1 = (s + 1) % segments
        faces += [(bottom, s, s1), (top, last + s1, last + s)]
    return Mesh(vertices.astype(np.float32), np.asarray(faces, dtype=np.int32))


def bend_upper_half(vertices: np.ndarray, degrees: float) -> np.ndarray:
    """A posed frame: the half above y = 0 rotated about the z axis (an elbow at the origin)."""
    t = np.radians(degrees)
    rotation = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    posed = vertices.astype(np.float64)
    upper = posed[:, 1] > 0
    posed[upper] = posed[upper] @ rotation.T
    return posed.astype(np.float32)


SOURCE = tube(radius=0.25, height=2.0, segments=24, rings=21)  # 506 vertices
TARGET = tube(radius=0.3, height=1.8, segments=20, rings=18, bulge=0.15)  # 362 vertices
POSE_DEGREES = (0.0, 8.0, 16.0, 24.0, 32.0, 40.0)

# ---------------------------------------------------------------------------------------
# Draco


def varint(value: int) -> bytes:
    """Unsigned LEB128, as Draco and frame_codec.h both write it."""
    out = bytearray()
    while value >= 0x80:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def draco_bytes(mesh: Mesh) -> bytes:
    """The mesh as a Draco 2.2 bitstream: sequential method, raw indices, float32 positions.

    The server accepts only Draco, and Python has no Draco package; nor does the
    repository offer one (rigless_native binds no Draco encoder, and no tool writes
    Draco files). But the simplest Draco mesh is short to write by hand, and it is what
    rigless's EncodeDraco writes with position_quantization_bits = 0 and
    compression_level = 0: when this test was written these bytes were compared with
    those of Draco 1.5.5's own encoder with the same settings (Debian's libdraco, on
    meshes of 5, 300 and 70,000 points) and were identical. The server decodes them with
    the real Draco library, and test_uploaded_mesh_keeps_positions_and_order checks
    what it decoded. Layout (draco/compression/mesh/mesh_sequential_{en,de}coder.cc,
    attributes/sequential_attribute_*):

      "DRACO", version 2.2, geometry 1 (triangular mesh), method 0 (sequential), flags u16 0
      varint face count, varint point count, 1 (indices stored directly), then the face
        indices as u8 (< 256 points), u16 LE (< 65536) or varints (< 2^21)
      1 attributes decoder; varint 1 attribute: type 0 (POSITION), data type 9 (FLOAT32),
        3 components, not normalised, varint unique id 0; decoder 0 (generic, lossless)
      the positions, float32 LE x, y, z per point, in vertex order
    Sequential coding keeps the vertex order, which the rest of the protocol relies on.
    """
    n, f = len(mesh.vertices), len(mesh.faces)
    assert n < 1 << 21, "varint indices cover fewer than 2^21 points"
    out = bytearray(b"DRACO" + bytes([2, 2, 1, 0]) + struct.pack("<H", 0))
    out += varint(f) + varint(n) + b"\x01"
    indices = mesh.faces.reshape(-1)
    if n < 256:
        out += indices.astype("<u1").tobytes()
    elif n < 1 << 16:
        out += indices.astype("<u2").tobytes()
    else:
        out += b"".join(varint(int(i)) for i in indices)
    out += b"\x01" + varint(1) + bytes([0, 9, 3, 0]) + varint(0) + b"\x00"
    out += np.ascontiguousarray(mesh.vertices, dtype="<f4").tobytes()
    return bytes(out)


def mesh_id_of(data: bytes) -> str:
    """The content address the protocol names a mesh by: lower-case hex SHA-256 of its bytes."""
    return hashlib.sha256(data).hexdigest()


# ---------------------------------------------------------------------------------------
# Frame codec (core/codec/frame_codec.h), implemented from its documented layout


class Encoding(enum.IntEnum):
    """PositionEncoding; test_encoding_numbers_match_the_proto keeps the two in step."""

    RAW_FLOAT32 = 0
    QUANTIZED = 1
    QUANTIZED_DELTA = 2
    QUANTIZED_LINEAR = 3  # residuals to 2·q[f-1] - q[f-2]


@dataclass(frozen=True)
class Frame:
    """One coded frame: the fields of rigless.v1.EncodedPositions."""

    encoding: Encoding
    deflated: bool
    vertex_count: int
    data: bytes

    def to_proto(self, pb: Any) -> Any:
        return pb.EncodedPositions(
            encoding=int(self.encoding),
            deflated=self.deflated,
            vertex_count=self.vertex_count,
            data=self.data,
        )

    @staticmethod
    def from_proto(message: Any) -> "Frame":
        return Frame(
            Encoding(message.encoding), message.deflated, message.vertex_count, message.data
        )


@dataclass(frozen=True)
class Box:
    """QuantizationBox: the fixed per-stream box coordinates are quantised on."""

    min: np.ndarray  # 3 float32
    max: np.ndarray  # 3 float32

    @staticmethod
    def around(rest: np.ndarray, margin: float = 0.5) -> "Box":
        """BoxAround: the bounding box grown on every side by margin × its largest extent."""
        lo, hi = rest.min(axis=0), rest.max(axis=0)
        grow = np.float32(margin) * (hi - lo).max()
        return Box(lo - grow, hi + grow)

    def step(self, bits: int) -> float:
        """QuantizationStep: the largest per-axis step; decoding is within half of it."""
        extent = self.max.astype(np.float64) - self.min.astype(np.float64)
        return float(extent.max() / ((1 << bits) - 1))

    def contains(self, vertices: np.ndarray) -> bool:
        return bool(np.all((vertices >= self.min) & (vertices <= self.max)))

    def to_proto(self, pb: Any) -> Any:
        return pb.QuantizationBox(min=self.min.tolist(), max=self.max.tolist())

    @staticmethod
    def from_proto(message: Any) -> "Box":
        assert len(message.min) == 3 and len(message.max) == 3, message
        return Box(np.array(message.min, np.float32), np.array(message.max, np.float32))


def zigzag(values: np.ndarray) -> np.ndarray:
    """Signed to unsigned, small magnitudes to small numbers: 0, -1, 1, -2 → 0, 1, 2, 3."""
    return np.where(values >= 0, 2 * values, -2 * values - 1)


def unzigzag(values: np.ndarray) -> np.ndarray:
    return (values >> 1) ^ -(values & 1)


def read_varints(payload: bytes, count: int) -> np.ndarray:
    """Exactly `count` LEB128 varints of at most 32 bits that fill `payload`."""
    values = np.empty(count, dtype=np.int64)
    pos = 0
    for k in range(count):
        value = shift = 0
        while True:
            if pos == len(payload):
                raise ValueError(f"frame data ends after {k} of {count} coordinates")
            byte = payload[pos]
            pos += 1
            value |= (byte & 0x7F) << shift
            shift += 7
            if not byte & 0x80:
                break
            if shift > 28:
                raise ValueError(f"varint of coordinate {k} is longer than 32 bits")
        values[k] = value
    if pos != len(payload):
        raise ValueError(f"{len(payload) - pos} bytes after the last of {count} coordinates")
    return values


def raw_frame(vertices: np.ndarray) -> Frame:
    """POSITION_ENCODING_RAW_FLOAT32: little-endian float32 x, y, z per vertex, not deflated."""
    return Frame(Encoding.RAW_FLOAT32, False, len(vertices), vertices.astype("<f4").tobytes())


class FrameEncoder:
    """FrameEncoder: codes one stream's frames, in order.

    A frame inside the box is quantised, q = round((x - min) / (max - min) · (2^bits - 1)),
    laid out planar (all x, all y, all z) and written as zigzag varints of q (key frame)
    or of q - q_previous (delta frame); a frame with a coordinate outside the box is raw
    float32 x, y, z per vertex and the next frame is a key frame again. zlib (level 1,
    as the C++ encoder) is kept only where it makes the payload smaller.
    """

    def __init__(self, box: Box, bits: int = 16, delta: bool = True, deflate: bool = True):
        self.box, self.bits, self.delta, self.deflate = box, bits, delta, deflate
        self._previous: Optional[np.ndarray] = None  # planar q of the previous frame

    def _quantise(self, vertices: np.ndarray) -> np.ndarray:
        levels = (1 << self.bits) - 1
        lo = self.box.min.astype(np.float64)
        scale = levels / (self.box.max.astype(np.float64) - lo)
        q = np.floor((vertices.astype(np.float64) - lo) * scale + 0.5).astype(np.int64)
        return np.minimum(q, levels).T.reshape(-1)  # planar

    def encode(self, vertices: np.ndarray) -> Frame:
        vertices = np.asarray(vertices, dtype=np.float32)
        if not self.box.contains(vertices):
            encoding, payload = Encoding.RAW_FLOAT32, raw_frame(vertices).data
            self._previous = None
        else:
            q = self._quantise(vertices)
            delta = self.delta and self._previous is not None and len(self._previous) == len(q)
            encoding = Encoding.QUANTIZED_DELTA if delta else Encoding.QUANTIZED
            values = zigzag(q - self._previous if delta else q)
            payload = b"".join(varint(int(v)) for v in values)
            self._previous = q if self.delta else None
        deflated = False
        if self.deflate:
            packed = zlib.compress(payload, 1)
            if len(packed) < len(payload):
                payload, deflated = packed, True
        return Frame(encoding, deflated, len(vertices), payload)


class FrameDecoder:
    """FrameDecoder: decodes one stream's frames in the order they were encoded."""

    def __init__(self, box: Box, bits: int = 16, step: float = 0.0):
        self.box, self.bits, self.step = box, bits, step
        self._previous: Optional[np.ndarray] = None
        self._previous2: Optional[np.ndarray] = None  # the frame before, same chain

    def decode(self, frame: Frame) -> np.ndarray:
        n = frame.vertex_count
        payload = zlib.decompress(frame.data) if frame.deflated else frame.data
        if frame.encoding == Encoding.RAW_FLOAT32:
            assert len(payload) == 12 * n, f"raw frame of {len(payload)} bytes for {n} vertices"
            self._previous = self._previous2 = None
            return np.frombuffer(payload, dtype="<f4").reshape(n, 3).astype(np.float32)
        values = unzigzag(read_varints(payload, 3 * n))
        if frame.encoding == Encoding.QUANTIZED_DELTA:
            assert self._previous is not None and len(self._previous) == 3 * n, (
                "delta frame without a previous quantised frame of the same size"
            )
            q = self._previous + values
        elif frame.encoding == Encoding.QUANTIZED_LINEAR:
            assert self._previous2 is not None and len(self._previous2) == 3 * n, (
                "linear frame without two previous quantised frames of the same size"
            )
            q = 2 * self._previous - self._previous2 + values
        else:
            q = values
        lo = self.box.min.astype(np.float64)
        hi = self.box.max.astype(np.float64)
        if self.step > 0:  # one step on every axis, levels 0..ceil(extent / step)
            levels = np.maximum(1, np.ceil((hi - lo) / self.step))
            step = np.full(3, self.step)
        else:
            levels = np.full(3, (1 << self.bits) - 1)
            step = (hi - lo) / levels
        q3 = q.reshape(3, n).T
        assert q3.min() >= 0 and np.all(q3.max(axis=0) <= levels), f"value outside 0..{levels}"
        self._previous2 = None if frame.encoding == Encoding.QUANTIZED else self._previous
        self._previous = q
        return np.minimum(lo + q3 * step, hi).astype(np.float32)


# ---------------------------------------------------------------------------------------
# gRPC helpers


def upload_requests(
    pb: Any, data: bytes, mesh_id: str, name: str, chunk_bytes: int = UPLOAD_CHUNK_BYTES
) -> list[Any]:
    """UploadMesh's client stream: a header naming the id and size, then the bytes in chunks."""
    header = pb.UploadHeader(mesh_id=mesh_id, total_bytes=len(data), name=name)
    chunks = [data[i : i + chunk_bytes] for i in range(0, len(data), chunk_bytes)]
    return [pb.UploadMeshRequest(header=header)] + [pb.UploadMeshRequest(chunk=c) for c in chunks]


def upload(stub: Any, pb: Any, data: bytes, name: str, mesh_id: Optional[str] = None) -> Any:
    """Uploads `data` under `mesh_id` (default: its true SHA-256); the UploadMeshResponse."""
    requests = upload_requests(pb, data, mesh_id or mesh_id_of(data), name)
    assert len(requests) > 2, "the test meshes are meant to need several chunks"
    return stub.UploadMesh(iter(requests), timeout=RPC_TIMEOUT)


def error_detail(error: grpc.RpcError, protos: SimpleNamespace) -> tuple[Any, Any]:
    """The google.rpc.Status of a failed call and the rigless.v1.ErrorDetail packed in it.

    The server sends them in the binary trailer `grpc-status-details-bin` (gRPC's rich
    error model); grpcio hands -bin metadata over already base64-decoded.
    """
    trailers = {key: value for key, value in error.trailing_metadata() or ()}
    assert "grpc-status-details-bin" in trailers, f"no rich status in {trailers}"
    status = protos.status.Status.FromString(trailers["grpc-status-details-bin"])
    assert status.code == error.code().value[0], (status.code, error.code())
    assert status.message == error.details()
    assert len(status.details) == 1, status
    detail = protos.pb.ErrorDetail()
    assert status.details[0].Unpack(detail), f"details hold {status.details[0].type_url}"
    return status, detail


def rpc_error(call: Any, *args: Any, **kwargs: Any) -> grpc.RpcError:
    """The RpcError that call(*args) raises (fails if it succeeds)."""
    with pytest.raises(grpc.RpcError) as caught:
        call(*args, **kwargs)
    return caught.value


def stream_transfer(stub: Any, pb: Any, header: Any, frames: Iterable[Frame]) -> list[Any]:
    """StreamTransfer: the header, then the frames with consecutive indices, then half-close."""

    def requests() -> Iterator[Any]:
        yield pb.StreamTransferRequest(header=header)
        for k, frame in enumerate(frames):
            index = header.first_frame_index + k
            source = pb.SourceFrame(index=index, positions=frame.to_proto(pb))
            yield pb.StreamTransferRequest(frame=source)

    return list(stub.StreamTransfer(requests(), timeout=RPC_TIMEOUT))


def proto_fields(data: bytes, number: int) -> list[Any]:
    """The values of field `number` in a serialized message (varint and bytes fields only).

    Enough of the protobuf wire format to read grpc.health.v1 and grpc.reflection.v1alpha
    responses without generated code: each field is a varint key (number << 3 | wire
    type) followed by a varint (type 0) or a varint length and that many bytes (type 2).
    """

    def read_varint(pos: int) -> tuple[int, int]:
        value = shift = 0
        while True:
            byte = data[pos]
            value |= (byte & 0x7F) << shift
            pos, shift = pos + 1, shift + 7
            if not byte & 0x80:
                return value, pos

    found, pos = [], 0
    while pos < len(data):
        key, pos = read_varint(pos)
        if key & 7 == 0:
            value, pos = read_varint(pos)
        elif key & 7 == 2:
            length, pos = read_varint(pos)
            value, pos = data[pos : pos + length], pos + length
        else:
            raise ValueError(f"wire type {key & 7} not handled")
        if key >> 3 == number:
            found.append(value)
    return found


HEALTH_CHECK = "/grpc.health.v1.Health/Check"
HEALTH_WATCH = "/grpc.health.v1.Health/Watch"
HEALTH_REQUEST = b""  # HealthCheckRequest{service: ""}: the server as a whole
SERVING = b"\x08\x01"  # HealthCheckResponse{status: SERVING (1)}: field 1, varint
NOT_SERVING = b"\x08\x02"
REFLECTION = "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo"
LIST_SERVICES = b"\x3a\x00"  # ServerReflectionRequest{list_services: ""}: field 7, length 0


def health_check(channel: grpc.Channel, timeout: float = 10.0) -> bytes:
    """grpc.health.v1.Health/Check with raw bytes (no serializers: bytes in, bytes out)."""
    return channel.unary_unary(HEALTH_CHECK)(HEALTH_REQUEST, timeout=timeout)


# ---------------------------------------------------------------------------------------
# Fixtures


@dataclass(frozen=True)
class Uploaded:
    """The source and target of the transfer tests, as uploaded to the shared server."""

    source_id: str
    target_id: str


@pytest.fixture(scope="module")
def uploaded(stub: Any, protos: SimpleNamespace) -> Uploaded:
    """SOURCE and TARGET uploaded once for every test that transfers between them."""
    ids = []
    for name, mesh in (("source-tube", SOURCE), ("target-tube", TARGET)):
        data = draco_bytes(mesh)
        response = upload(stub, protos.pb, data, name)
        assert response.vertex_count == len(mesh.vertices)
        ids.append(mesh_id_of(data))
    return Uploaded(*ids)


# ---------------------------------------------------------------------------------------
# Tests


def test_encoding_numbers_match_the_proto(protos: SimpleNamespace) -> None:
    """The codec above names encodings by the proto's numbers."""
    for encoding in Encoding:
        assert protos.pb.PositionEncoding.Value(f"POSITION_ENCODING_{encoding.name}") == encoding


def test_model_info_reports_model_and_limits(
    stub: Any, protos: SimpleNamespace, server: ServerProcess
) -> None:
    """GetModelInfo: the weights the server loaded, its configuration and its flags' limits."""
    info = stub.GetModelInfo(protos.pb.GetModelInfoRequest(), timeout=RPC_TIMEOUT)

    flags = server.flags
    assert info.server_version == server.serving["version"] != ""
    assert info.weights_sha256 == hashlib.sha256(Path(flags["model"]).read_bytes()).hexdigest()
    assert info.weights_sha256 == server.serving["weights_sha256"]
    assert info.weights_format != ""
    config = json.loads(info.model_config_json)
    assert config["num_parts"] == info.num_parts == 40  # the tiny model (models/tiny/README.md)
    assert config["proxy_face_budget"] == info.proxy_face_budget > 0
    assert info.replica == flags["replica"]

    limits = info.limits
    assert limits.max_vertices == flags["max-vertices"]
    assert limits.max_faces == flags["max-faces"]
    assert limits.max_upload_bytes == flags["max-upload-mib"] << 20
    assert limits.max_frames_per_stream == flags["max-frames-per-stream"]
    assert limits.max_concurrent_streams == flags["max-streams"]


def test_upload_makes_a_missing_mesh_present(stub: Any, protos: SimpleNamespace) -> None:
    """HasMeshes → UploadMesh (chunked) → HasMeshes; a second upload is answered from cache."""
    pb = protos.pb
    mesh = tube(radius=0.4, height=1.0, segments=16, rings=9)  # used by no other test
    data = draco_bytes(mesh)
    mesh_id = mesh_id_of(data)
    never_uploaded = mesh_id_of(data + b"never uploaded")

    missing = stub.HasMeshes(pb.HasMeshesRequest(mesh_ids=[mesh_id]), timeout=RPC_TIMEOUT)
    assert list(missing.missing_mesh_ids) == [mesh_id]

    first = upload(stub, pb, data, name="has-meshes-tube")
    assert first.mesh_id == mesh_id
    assert first.vertex_count == len(mesh.vertices)
    assert first.face_count == len(mesh.faces)
    assert first.degenerate_faces_dropped == 0
    assert first.proxy_vertex_count > 0
    assert not first.already_present

    missing = stub.HasMeshes(
        pb.HasMeshesRequest(mesh_ids=[mesh_id, never_uploaded]), timeout=RPC_TIMEOUT
    )
    assert list(missing.missing_mesh_ids) == [never_uploaded]

    again = upload(stub, pb, data, name="has-meshes-tube")
    assert again.already_present
    assert (again.mesh_id, again.vertex_count, again.face_count) == (
        mesh_id,
        first.vertex_count,
        first.face_count,
    )


def test_uploaded_mesh_keeps_positions_and_order(
    stub: Any, protos: SimpleNamespace, uploaded: Uploaded
) -> None:
    """The server decoded the hand-written Draco bytes to exactly this mesh, in this order.

    The analytic transfer (target part transforms = source part transforms) of the rest
    pose of a mesh onto itself is the identity, so it hands back the positions the server
    holds for the mesh: any change of vertex order or position would show.
    """
    pb = protos.pb
    request = pb.TransferRequest(
        source_mesh_id=uploaded.source_id,
        target_mesh_id=uploaded.source_id,
        options=pb.TransferOptions(analytic=True, output_coding=pb.FrameCoding(bits=24)),
        source_positions=raw_frame(SOURCE.vertices).to_proto(pb),
    )
    response = stub.Transfer(request, timeout=RPC_TIMEOUT)
    box = Box.from_proto(response.target_box)
    held = FrameDecoder(box, bits=24).decode(Frame.from_proto(response.target_positions))
    np.testing.assert_allclose(held, SOURCE.vertices, rtol=0, atol=1e-5)


def test_upload_with_wrong_hash_is_rejected(stub: Any, protos: SimpleNamespace) -> None:
    """The server re-hashes the bytes: INVALID_ARGUMENT, reason HASH_MISMATCH, nothing cached."""
    pb = protos.pb
    data = draco_bytes(tube(radius=0.2, height=1.5, segments=12, rings=12))
    wrong_id = mesh_id_of(b"not these bytes")

    error = rpc_error(upload, stub, pb, data, "wrong-hash-tube", mesh_id=wrong_id)
    assert error.code() == grpc.StatusCode.INVALID_ARGUMENT
    _, detail = error_detail(error, protos)
    assert detail.reason == "HASH_MISMATCH"
    assert detail.field == "header.mesh_id"
    assert mesh_id_of(data) in error.details()  # the message says what the bytes hash to

    missing = stub.HasMeshes(pb.HasMeshesRequest(mesh_ids=[wrong_id]), timeout=RPC_TIMEOUT)
    assert list(missing.missing_mesh_ids) == [wrong_id]


def unary_reference(
    stub: Any, pb: Any, uploaded: Uploaded, source: Frame
) -> tuple[np.ndarray, Box]:
    """Transfer of one raw pose with 24-bit key frames out: the near-exact result, and its box."""
    exact = pb.FrameCoding(bits=24, delta=False, deflate=False)
    request = pb.TransferRequest(
        source_mesh_id=uploaded.source_id,
        target_mesh_id=uploaded.target_id,
        options=pb.TransferOptions(output_coding=exact),
        source_positions=source.to_proto(pb),
    )
    response = stub.Transfer(request, timeout=RPC_TIMEOUT)
    frame = Frame.from_proto(response.target_positions)
    assert frame.vertex_count == len(TARGET.vertices)
    assert frame.encoding in (Encoding.QUANTIZED, Encoding.RAW_FLOAT32)  # never a delta
    assert not frame.deflated
    box = Box.from_proto(response.target_box)
    return FrameDecoder(box, bits=24).decode(frame), box


@pytest.mark.parametrize(("source_coding", "first_frame_index"), [("raw", 0), ("quantized", 17)])
def test_stream_transfer_matches_unary_transfer(
    stub: Any,
    protos: SimpleNamespace,
    server: ServerProcess,
    uploaded: Uploaded,
    source_coding: str,
    first_frame_index: int,
) -> None:
    """StreamTransfer answers StreamStarted, then one frame per source frame, in order, with
    the result a unary Transfer gives for that pose, up to the output quantisation.

    Source frames go up either as raw float32 or quantised by the Python encoder (a key
    frame, then deltas, deflated where smaller); the server answers with its default
    coding (a step of 1e-4 of the target's height, delta or linear frames, deflate),
    decoded here. The reference for each pose is a
    unary Transfer, with 24-bit key frames out, of the source positions the server should
    have decoded: the raw frame, or the quantised chain as the Python decoder reads it,
    sent raw. So a disagreement between the two sides' codecs shows in the results.
    """
    pb = protos.pb
    poses = [bend_upper_half(SOURCE.vertices, d) for d in POSE_DEGREES]
    # A frame moved sideways by more than the boxes' margins leaves them: it is sent raw
    # both ways, and the frame after it is a key frame again.
    poses.insert(4, poses[3] + np.float32([3, 0, 0]))
    n = len(poses)
    q, d, raw = Encoding.QUANTIZED, Encoding.QUANTIZED_DELTA, Encoding.RAW_FLOAT32
    quantized_encodings = [q, d, d, d, raw, q, d]
    source_box: Optional[Box] = None  # raw frames need no box
    if source_coding == "raw":
        frames = [raw_frame(p) for p in poses]
        references = frames
    else:
        source_box = Box.around(SOURCE.vertices)
        encoder = FrameEncoder(source_box, bits=16, delta=True, deflate=True)
        frames = [encoder.encode(p) for p in poses]
        assert [f.encoding for f in frames] == quantized_encodings
        assert all(f.deflated for f in frames)  # smooth motion deflates well
        source_decoder = FrameDecoder(source_box, bits=16)
        decoded = [source_decoder.decode(f) for f in frames]
        bound = source_box.step(16) / 2 + float(np.spacing(np.float32(4)))  # |coordinates| < 4
        for pose, positions in zip(poses, decoded):
            assert float(np.abs(positions - pose).max()) <= bound
        references = [raw_frame(positions) for positions in decoded]
    unary = [unary_reference(stub, pb, uploaded, r) for r in references]
    expected = [positions for positions, _ in unary]

    header = pb.StreamHeader(
        source_mesh_id=uploaded.source_id,
        target_mesh_id=uploaded.target_id,
        options=pb.TransferOptions(),  # default output coding
        first_frame_index=first_frame_index,
        frame_count=n,
        source_coding=pb.FrameCoding(bits=16, delta=True, deflate=True),
    )
    if source_box is not None:
        header.source_box.CopyFrom(source_box.to_proto(pb))
    responses = stream_transfer(stub, pb, header, frames)

    assert [r.WhichOneof("payload") for r in responses] == ["started"] + ["frame"] * n
    started = responses[0].started
    assert started.target_vertex_count == len(TARGET.vertices)
    coding = started.target_coding
    # Defaults resolved: the error bound 1e-4 of the target's height, as a step.
    assert (coding.delta, coding.deflate) == (True, True)
    assert coding.max_error_of_height == pytest.approx(1e-4)
    height = float(TARGET.vertices[:, 1].max() - TARGET.vertices[:, 1].min())
    assert 0.999 * 2e-4 * height < coding.step <= 2e-4 * height
    assert started.replica == server.flags["replica"]
    target_box = Box.from_proto(started.target_box)
    around_target = Box.around(TARGET.vertices)  # the server's box is BoxAround(target rest)
    np.testing.assert_allclose(target_box.min, around_target.min, rtol=1e-6)
    np.testing.assert_allclose(target_box.max, around_target.max, rtol=1e-6)
    for _, box in unary:  # and the same for every call
        assert np.array_equal(box.min, target_box.min) and np.array_equal(box.max, target_box.max)

    out_frames = [r.frame for r in responses[1:]]
    assert [f.index for f in out_frames] == list(range(first_frame_index, first_frame_index + n))
    coded = [Frame.from_proto(f.positions) for f in out_frames]
    # Delta or linear (whichever has the smaller residuals) two frames after a key frame.
    linear = Encoding.QUANTIZED_LINEAR
    for k, (got_encoding, want) in enumerate(zip([f.encoding for f in coded], quantized_encodings)):
        chain = k in (2, 3)  # a key frame and a delta frame before them
        assert got_encoding == want or (chain and got_encoding == linear), (k, got_encoding)

    # Each side is within half its step of the true result, plus float32 rounding.
    tolerance = coding.step / 2 + target_box.step(24) / 2
    tolerance += 2 * float(np.spacing(np.abs(np.stack(expected)).max(), dtype=np.float32))
    decoder = FrameDecoder(target_box, step=coding.step)
    for k, (frame, reference) in enumerate(zip(coded, expected)):
        got = decoder.decode(frame)
        assert got.shape == (len(TARGET.vertices), 3)
        error = float(np.abs(got - reference).max())
        assert error <= tolerance, f"frame {k}: off by {error}; tolerance {tolerance}"
    assert np.abs(expected[-1] - expected[0]).max() > 100 * tolerance, "the pose changed nothing"


def pose_part_skin(skin: Any, coding: Any, frame: Any) -> np.ndarray:
    """The target posed by one frame of a transforms stream, as rigless.proto's PartSkin,
    PartTransformCoding and QuantizedPartTransforms describe it:
    v_i = centre + scale · Σ_j w_ij (R_p (v̄_i − C_p) + C_p + t_p), p = part_ids[i, j]."""
    n, k, parts = skin.vertex_count, skin.influences, skin.num_parts
    rest = np.frombuffer(skin.rest_positions, dtype="<f4").reshape(n, 3).astype(np.float64)
    ids = np.frombuffer(skin.part_ids, dtype=np.uint8).reshape(n, k)
    weights = np.frombuffer(skin.weights, dtype="<f4").reshape(n, k).astype(np.float64)
    centres = np.asarray(skin.part_centres, dtype=np.float64).reshape(parts, 3)
    t = np.asarray(frame.translations, dtype=np.float64).reshape(parts, 3) * coding.translation_step
    q = np.asarray(frame.rotations, dtype=np.float64).reshape(parts, 4) * coding.rotation_step
    w, x, y, z = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    rotations = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )
    posed = np.zeros((n, 3))
    for j in range(k):
        p = ids[:, j]
        moved = np.einsum("nab,nb->na", rotations[p], rest - centres[p]) + centres[p] + t[p]
        posed += weights[:, j : j + 1] * moved
    return np.asarray(skin.centre) + skin.scale * posed


def test_part_transforms_stream_poses_like_unary_transfer(
    stub: Any, protos: SimpleNamespace, uploaded: Uploaded
) -> None:
    """FRAME_OUTPUT_PART_TRANSFORMS: StreamStarted, the target's PartSkin in skin_chunk
    messages, then K quantised part transforms per frame. Posed here from the proto's words
    alone, each frame is within the output error bound of a unary Transfer of the pose."""
    pb = protos.pb
    poses = [bend_upper_half(SOURCE.vertices, d) for d in POSE_DEGREES]
    header = pb.StreamHeader(
        source_mesh_id=uploaded.source_id,
        target_mesh_id=uploaded.target_id,
        options=pb.TransferOptions(output=pb.FRAME_OUTPUT_PART_TRANSFORMS),
        frame_count=len(poses),
    )
    responses = stream_transfer(stub, pb, header, [raw_frame(p) for p in poses])
    kinds = [r.WhichOneof("payload") for r in responses]
    chunks = kinds.count("skin_chunk")
    assert kinds == ["started"] + ["skin_chunk"] * chunks + ["frame"] * len(poses)
    started = responses[0].started
    skin_bytes = b"".join(r.skin_chunk for r in responses[1 : 1 + chunks])
    assert len(skin_bytes) == started.skin_bytes
    skin = pb.PartSkin.FromString(skin_bytes)
    assert skin.vertex_count == len(TARGET.vertices)
    tolerance = started.target_coding.step / 2  # the same bound as the vertex stream
    for pose, response in zip(poses, responses[1 + chunks :]):
        assert not response.frame.HasField("positions")
        got = pose_part_skin(skin, started.transform_coding, response.frame.part_transforms)
        reference, box = unary_reference(stub, pb, uploaded, raw_frame(pose))
        error = float(np.abs(got - reference).max())
        assert error <= tolerance + box.step(24) / 2 + 1e-5, f"off by {error}; bound {tolerance}"
    assert np.abs(got - TARGET.vertices).max() > 100 * tolerance, "the pose changed nothing"


def test_transfer_takes_quantized_key_frames(
    stub: Any, protos: SimpleNamespace, uploaded: Uploaded
) -> None:
    """A unary Transfer of a quantised key frame (with its box and bits) decodes it as we do.

    The same pose sent raw, as the Python decoder reads the key frame, gives the same
    result; a delta frame is refused, since a unary call has no previous frame.
    """
    pb = protos.pb
    box = Box.around(SOURCE.vertices)
    key = FrameEncoder(box, bits=12, delta=False).encode(bend_upper_half(SOURCE.vertices, 25))
    assert key.encoding == Encoding.QUANTIZED

    request = pb.TransferRequest(
        source_mesh_id=uploaded.source_id,
        target_mesh_id=uploaded.target_id,
        options=pb.TransferOptions(output_coding=pb.FrameCoding(bits=24)),
        source_positions=key.to_proto(pb),
        source_box=box.to_proto(pb),
        source_coding=pb.FrameCoding(bits=12),
    )
    response = stub.Transfer(request, timeout=RPC_TIMEOUT)
    target_box = Box.from_proto(response.target_box)
    got = FrameDecoder(target_box, bits=24).decode(Frame.from_proto(response.target_positions))
    as_raw = raw_frame(FrameDecoder(box, bits=12).decode(key))
    expected, _ = unary_reference(stub, pb, uploaded, as_raw)
    np.testing.assert_allclose(got, expected, rtol=0, atol=target_box.step(24))

    stream_encoder = FrameEncoder(box, bits=12)
    stream_encoder.encode(bend_upper_half(SOURCE.vertices, 20))  # a key frame, then
    delta = stream_encoder.encode(bend_upper_half(SOURCE.vertices, 25))  # a delta frame
    assert delta.encoding == Encoding.QUANTIZED_DELTA
    request.source_positions.CopyFrom(delta.to_proto(pb))
    error = rpc_error(stub.Transfer, request, timeout=RPC_TIMEOUT)
    assert error.code() == grpc.StatusCode.INVALID_ARGUMENT
    _, detail = error_detail(error, protos)
    assert (detail.reason, detail.field) == ("INVALID_REQUEST", "source_positions.encoding")


def test_unknown_mesh_is_not_found(stub: Any, protos: SimpleNamespace, uploaded: Uploaded) -> None:
    """A replica without a mesh answers NOT_FOUND naming it (the client then uploads it)."""
    pb = protos.pb
    unknown = mesh_id_of(b"a mesh nobody uploaded")
    pose = raw_frame(SOURCE.vertices)

    error = rpc_error(
        stub.Transfer,
        pb.TransferRequest(
            source_mesh_id=uploaded.source_id,
            target_mesh_id=unknown,
            source_positions=pose.to_proto(pb),
        ),
        timeout=RPC_TIMEOUT,
    )
    assert error.code() == grpc.StatusCode.NOT_FOUND
    _, detail = error_detail(error, protos)
    assert detail.reason == "MESH_NOT_FOUND"
    assert list(detail.missing_mesh_ids) == [unknown]

    # A stream fails the same way, before its StreamStarted.
    header = pb.StreamHeader(source_mesh_id=unknown, target_mesh_id=uploaded.target_id)
    error = rpc_error(stream_transfer, stub, pb, header, [pose])
    assert error.code() == grpc.StatusCode.NOT_FOUND
    _, detail = error_detail(error, protos)
    assert detail.reason == "MESH_NOT_FOUND"
    assert list(detail.missing_mesh_ids) == [unknown]


def test_health_check_is_serving(channel: grpc.Channel) -> None:
    """grpc.health.v1.Health/Check for the whole server (service "") says SERVING."""
    assert health_check(channel) == SERVING


def test_reflection_lists_the_retarget_service(channel: grpc.Channel) -> None:
    """Server reflection (what grpcurl uses) lists rigless.v1.Retarget and the health service."""
    call = channel.stream_stream(REFLECTION)
    responses = list(call(iter([LIST_SERVICES]), timeout=RPC_TIMEOUT))
    assert len(responses) == 1
    (listing,) = proto_fields(responses[0], 6)  # ServerReflectionResponse.list_services_response
    names = [proto_fields(s, 1)[0].decode() for s in proto_fields(listing, 1)]  # service[].name
    assert "rigless.v1.Retarget" in names, names
    assert "grpc.health.v1.Health" in names, names


def test_sigterm_turns_health_off_then_exits_0(own_server: ServerProcess) -> None:
    """SIGTERM: health turns NOT_SERVING, the server drains, logs it and exits with 0.

    A Health/Watch opened before the signal sees SERVING, then NOT_SERVING. It is then
    cancelled here: an open Watch is a call in flight, which would hold the drain for the
    whole --grace period.
    """
    channel = own_server.connect()
    try:
        assert health_check(channel) == SERVING
        watch = channel.unary_stream(HEALTH_WATCH)(HEALTH_REQUEST, timeout=RPC_TIMEOUT)
        assert next(watch) == SERVING

        own_server.process.send_signal(signal.SIGTERM)
        try:
            after = next(watch)
        except grpc.RpcError as error:  # the watch may also just end with the server
            assert error.code() in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.CANCELLED)
        else:
            assert after == NOT_SERVING
        watch.cancel()

        code = own_server.wait_for_exit()
        assert code == 0, own_server.log_text()
        error = rpc_error(health_check, channel, timeout=5)
        assert error.code() == grpc.StatusCode.UNAVAILABLE
    finally:
        channel.close()
    events = [e.get("event") for e in own_server.events()]
    assert events[-4:] == ["signal", "draining", "refusing_new_calls", "stopped"], own_server.log_text()
