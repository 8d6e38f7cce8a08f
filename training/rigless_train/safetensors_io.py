"""A minimal safetensors writer and strict reader (docs/weights-format.md §Container).

Layout: u64 little-endian header length L, L bytes of UTF-8 JSON (padded with spaces so that
8 + L is a multiple of 8), then the tensor bytes (little-endian, row-major, contiguous).
Header: {name: {"dtype": "F32", "shape": [...], "data_offsets": [begin, end]}, ...,
"__metadata__": {str: str}}; offsets are relative to the start of the data section, and the
tensors tile the data section exactly (no gaps, no overlaps).
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np
import torch

_DTYPES: dict[str, tuple[torch.dtype, str]] = {
    "F64": (torch.float64, "<f8"),
    "F32": (torch.float32, "<f4"),
    "F16": (torch.float16, "<f2"),
    "I64": (torch.int64, "<i8"),
    "I32": (torch.int32, "<i4"),
    "I16": (torch.int16, "<i2"),
    "I8": (torch.int8, "i1"),
    "U8": (torch.uint8, "u1"),
    "BOOL": (torch.bool, "?"),
}
_BY_TORCH = {t: name for name, (t, _) in _DTYPES.items()}
# A header larger than this is rejected before it is read (a corrupt length field).
MAX_HEADER_BYTES = 100 * 1024 * 1024


class SafetensorsError(ValueError):
    """A file that is not a valid safetensors file; the message names the file and field."""


def write_safetensors(
    path: str | os.PathLike[str], tensors: dict[str, torch.Tensor], metadata: dict[str, str]
) -> None:
    """Writes tensors (any device; copied to CPU) in the given order, atomically (tmp+rename)."""
    header: dict[str, object] = {}
    for key, value in metadata.items():
        if not isinstance(key, str) or not isinstance(value, str):
            raise TypeError(f"metadata must map str to str, got {key!r}: {type(value).__name__}")
    if metadata:
        header["__metadata__"] = dict(metadata)
    blobs = []
    offset = 0
    for name, tensor in tensors.items():
        if name == "__metadata__":
            raise ValueError("tensor name '__metadata__' is reserved")
        if tensor.dtype not in _BY_TORCH:
            raise TypeError(f"tensor {name!r}: unsupported dtype {tensor.dtype}")
        dtype_name = _BY_TORCH[tensor.dtype]
        array = tensor.detach().cpu().contiguous().numpy().astype(_DTYPES[dtype_name][1], copy=False)
        blob = array.tobytes(order="C")
        header[name] = {
            "dtype": dtype_name,
            "shape": list(tensor.shape),
            "data_offsets": [offset, offset + len(blob)],
        }
        blobs.append(blob)
        offset += len(blob)
    text = json.dumps(header, separators=(",", ":")).encode("utf-8")
    text += b" " * (-(8 + len(text)) % 8)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(text)))
        f.write(text)
        for blob in blobs:
            f.write(blob)
    os.replace(tmp, path)


def read_safetensors(
    path: str | os.PathLike[str],
) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """Reads (tensors on CPU in file order, metadata). Raises SafetensorsError for a truncated
    or corrupt file: bad header length, invalid JSON, unknown dtype, a shape that does not
    match its byte range, ranges outside the file, gaps, overlaps or trailing bytes."""
    data = Path(path).read_bytes()
    where = str(path)
    if len(data) < 8:
        raise SafetensorsError(f"{where}: {len(data)} bytes, shorter than the 8-byte header length")
    (length,) = struct.unpack("<Q", data[:8])
    if length > MAX_HEADER_BYTES or 8 + length > len(data):
        raise SafetensorsError(
            f"{where}: header length {length} exceeds the file ({len(data)} bytes) or the "
            f"{MAX_HEADER_BYTES}-byte limit (truncated or not a safetensors file)"
        )
    try:
        header = json.loads(data[8 : 8 + length].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SafetensorsError(f"{where}: header is not UTF-8 JSON: {e}") from e
    if not isinstance(header, dict):
        raise SafetensorsError(f"{where}: header must be a JSON object")
    metadata = header.pop("__metadata__", {})
    if not isinstance(metadata, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in metadata.items()
    ):
        raise SafetensorsError(f"{where}: __metadata__ must map strings to strings")
    body = memoryview(data)[8 + length :]
    spans = []
    tensors: dict[str, torch.Tensor] = {}
    for name, entry in header.items():
        if not isinstance(entry, dict) or set(entry) != {"dtype", "shape", "data_offsets"}:
            raise SafetensorsError(f"{where}: tensor {name!r} needs exactly dtype, shape, data_offsets")
        dtype_name, shape, offsets = entry["dtype"], entry["shape"], entry["data_offsets"]
        if dtype_name not in _DTYPES:
            raise SafetensorsError(f"{where}: tensor {name!r} has unknown dtype {dtype_name!r}")
        if not isinstance(shape, list) or not all(isinstance(d, int) and d >= 0 for d in shape):
            raise SafetensorsError(f"{where}: tensor {name!r} has invalid shape {shape!r}")
        if (
            not isinstance(offsets, list)
            or len(offsets) != 2
            or not all(isinstance(o, int) for o in offsets)
            or not 0 <= offsets[0] <= offsets[1] <= len(body)
        ):
            raise SafetensorsError(
                f"{where}: tensor {name!r} data_offsets {offsets!r} outside the "
                f"{len(body)}-byte data section (truncated file?)"
            )
        torch_dtype, np_dtype = _DTYPES[dtype_name]
        count = int(np.prod(shape)) if shape else 1
        if count * np.dtype(np_dtype).itemsize != offsets[1] - offsets[0]:
            raise SafetensorsError(
                f"{where}: tensor {name!r} shape {shape} {dtype_name} needs "
                f"{count * np.dtype(np_dtype).itemsize} bytes, data_offsets span "
                f"{offsets[1] - offsets[0]}"
            )
        spans.append((offsets[0], offsets[1], name))
        array = np.frombuffer(body[offsets[0] : offsets[1]], dtype=np_dtype, count=count)
        tensors[name] = torch.from_numpy(array.astype(array.dtype.newbyteorder("="))).reshape(shape)
    position = 0
    for begin, end, name in sorted(spans):
        if begin != position:
            raise SafetensorsError(
                f"{where}: tensor {name!r} starts at {begin}, expected {position} "
                "(gap or overlap in the data section)"
            )
        position = end
    if position != len(body):
        raise SafetensorsError(
            f"{where}: data section has {len(body)} bytes, tensors cover {position}"
        )
    return tensors, metadata
