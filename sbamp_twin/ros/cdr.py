"""Vectorised CDR encoding for ROS 2 messages whose byte layout is fixed once their strings
and sequence lengths are.

A prototype message (built by ``ros.convert``, so the layout is the real one) is
serialized once (``serialize_cdr``) with a distinct sentinel in every varying scalar field and a
distinct pattern in every varying array; the byte offset of each field is where its
sentinel lands. Encoding is then a copy of the template plus one fancy-indexed write per
dtype (and one slice write per array). rosbags' serializer costs ~60 us for a LaserScan
and ~0.7 ms for a 20-pose Path; this costs a few us. Tests check the bytes equal rosbags'.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

_SIZES = {"<f8": 8, "<f4": 4, "<i4": 4, "<u4": 4, "i1": 1}

# ROS base type -> struct code (little endian); sizes are also the CDR alignments.
_BASE = {
    "bool": "?",
    "byte": "B",
    "char": "B",
    "int8": "b",
    "uint8": "B",
    "int16": "h",
    "uint16": "H",
    "int32": "i",
    "uint32": "I",
    "int64": "q",
    "uint64": "Q",
    "float32": "f",
    "float64": "d",
}
_CDR_LE_HEADER = b"\x00\x01\x00\x00"
_BASE_NODE, _NAME_NODE, _ARRAY_NODE, _SEQUENCE_NODE = 1, 2, 3, 4  # rosbags' Nodetype values


def serialize_cdr(store: Any, msg: Any, typename: str) -> bytes:
    """``msg`` as little-endian CDR, walking the type's field definitions in ``store``.

    The same bytes as rosbags' ``store.serialize_cdr`` (a test checks every topic), but
    interpreted: rosbags generates and compiles a serializer on the first use of each
    type (~5-15 ms apiece, ~70 ms per run for the recorder's types), which is more than
    the recorder spends on the prototypes and rare messages this is used for.
    """
    out = bytearray(_CDR_LE_HEADER)
    _write_message(store, out, msg, typename)
    return bytes(out)


def _pad(out: bytearray, size: int) -> None:
    rem = (len(out) - 4) % size  # alignment counts from the end of the 4-byte header
    if rem:
        out.extend(bytes(size - rem))


def _write_base(out: bytearray, typ: str, value: Any) -> None:
    if typ == "string":
        data = str(value).encode()
        _pad(out, 4)
        out.extend(struct.pack("<I", len(data) + 1))
        out.extend(data)
        out.append(0)
        return
    code = _BASE[typ]
    size = struct.calcsize(code)
    _pad(out, size)
    out.extend(struct.pack("<" + code, value))


def _write_many(store: Any, out: bytearray, node: tuple, values: Any) -> None:
    kind, detail = node
    if kind == _BASE_NODE and detail[0] != "string":
        arr = np.asarray(values, dtype="<" + _BASE[detail[0]]).reshape(-1)
        if arr.size:
            _pad(out, arr.itemsize)
            out.extend(arr.tobytes())
        return
    for value in values:
        _write_field(store, out, node, value)


def _write_field(store: Any, out: bytearray, node: tuple, value: Any) -> None:
    kind, detail = node
    if kind == _BASE_NODE:
        _write_base(out, detail[0], value)
    elif kind == _NAME_NODE:
        _write_message(store, out, value, detail)
    elif kind == _ARRAY_NODE:
        _write_many(store, out, detail[0], value)
    elif kind == _SEQUENCE_NODE:
        _pad(out, 4)
        out.extend(struct.pack("<I", len(value)))
        _write_many(store, out, detail[0], value)
    else:
        raise ValueError(f"unknown field node {node!r}")


def _write_message(store: Any, out: bytearray, msg: Any, typename: str) -> None:
    _, fields = store.fielddefs[typename]
    for name, node in fields:
        _write_field(store, out, node, getattr(msg, name))


def _set_path(msg: Any, path: str, value: Any) -> None:
    *parents, leaf = path.split(".")
    for part in parents:
        msg = msg[int(part)] if part.isdigit() else getattr(msg, part)
    setattr(msg, leaf, value)


def _sentinel(k: int, dtype: str) -> float | int:
    if dtype in ("<i4", "<u4"):
        return 0x5A5A0000 + 17 * k
    if dtype == "<f4":
        return -3.0e37 * (1.0 + (k % 512) / 1024.0) * (0.5 if k >= 512 else 1.0)
    return -7.0e300 * (1.0 + k / 64.0)


def _pattern(n: int, dtype: str) -> np.ndarray:
    if dtype == "i1":
        return (np.arange(n) % 97 + 3).astype(np.int8)
    return (np.arange(n) * 1.25 + 1.0e-3 + 1234.5).astype(dtype)


class FixedLayoutCdr:
    """CDR bytes of one message layout: scalar ``fields`` (dotted path, dtype) and arrays.

    ``arrays`` are (dotted path, dtype, length); the prototype must already hold arrays of
    those lengths (their contents are replaced by a pattern to find them).
    """

    def __init__(
        self,
        store: Any,
        typename: str,
        prototype: Any,
        fields: list[tuple[str, str]],
        arrays: list[tuple[str, str, int]] | None = None,
    ) -> None:
        arrays = arrays or []
        for k, (path, dtype) in enumerate(fields):
            _set_path(prototype, path, _sentinel(k, dtype))
        for path, dtype, n in arrays:
            _set_path(prototype, path, _pattern(n, dtype))
        raw = serialize_cdr(store, prototype, typename)
        self.template = np.frombuffer(raw, dtype=np.uint8)
        self.size = len(raw)
        offsets: list[int] = []
        for k, (path, dtype) in enumerate(fields):
            needle = np.array([_sentinel(k, dtype)], dtype=dtype).tobytes()
            if raw.count(needle) != 1:
                raise ValueError(f"cannot locate {typename}.{path} in its CDR template")
            offsets.append(raw.index(needle))
        self.offsets = offsets
        # one byte-index array per dtype: rows of values of that dtype land there in one go
        self._groups: list[tuple[str, np.ndarray, np.ndarray]] = []
        for dtype in sorted({d for _, d in fields}):
            cols = [j for j, (_, d) in enumerate(fields) if d == dtype]
            size = _SIZES[dtype]
            idx = (np.array([offsets[j] for j in cols])[:, None] + np.arange(size)).reshape(-1)
            self._groups.append((dtype, np.array(cols), idx))
        self._arrays: list[tuple[int, str, int]] = []
        for path, dtype, n in arrays:
            needle = _pattern(n, dtype).tobytes()
            at = raw.find(needle)
            if at < 0 or (n and raw.find(needle, at + 1) >= 0):
                raise ValueError(f"cannot locate {typename}.{path} in its CDR template")
            self._arrays.append((at, dtype, n))

    def encode_rows(self, rows: np.ndarray, arrays: list[np.ndarray] = ()) -> np.ndarray:  # type: ignore[assignment]
        """``rows[:, j]`` holds the values of field j, ``arrays[i]`` (N, length) the values
        of array i; returns (N, size) uint8, one message per row."""
        rows = np.asarray(rows, dtype=np.float64)
        n = len(rows)
        out = np.tile(self.template, (n, 1))
        for dtype, cols, idx in self._groups:
            vals = np.ascontiguousarray(rows[:, cols], dtype=dtype)
            out[:, idx] = vals.view(np.uint8).reshape(n, -1)
        for (at, dtype, length), a in zip(self._arrays, arrays, strict=True):
            a = np.ascontiguousarray(a, dtype=dtype).reshape(n, -1)
            if a.shape[1] != length:
                raise ValueError(f"arrays of {a.shape[1]} values for a template of {length}")
            out[:, at : at + length * _SIZES[dtype]] = a.view(np.uint8)
        return out

    def encode(self, rows: np.ndarray) -> list[bytes]:
        """One CDR payload per row of ``rows`` (see ``encode_rows``)."""
        return [r.tobytes() for r in self.encode_rows(rows)]

    def encode_with_tail(self, values: Any, tail: np.ndarray) -> bytes:
        """One message whose only array is its last field (e.g. OccupancyGrid.data):
        the scalar part from the template, then the array's bytes (one copy fewer)."""
        ((at, dtype, n),) = self._arrays
        a = np.ascontiguousarray(tail, dtype=dtype).reshape(-1)
        if a.size != n or at + n * _SIZES[dtype] != self.size:
            raise ValueError(f"array of {a.size} values for a template of {n} at its end")
        head = self.template[:at].copy()
        vals = np.asarray(values, dtype=np.float64)
        for dtype_, cols, idx in self._groups:
            head[idx] = vals[cols].astype(dtype_).view(np.uint8)
        return head.tobytes() + a.tobytes()

    def encode_one(self, values: Any, arrays: list[np.ndarray] = ()) -> bytes:  # type: ignore[assignment]
        """One message: scalar field values in ``fields`` order, arrays in ``arrays`` order."""
        out = self.template.copy()
        vals = np.asarray(values, dtype=np.float64)
        for dtype, cols, idx in self._groups:
            out[idx] = vals[cols].astype(dtype).view(np.uint8)
        for (at, dtype, n), a in zip(self._arrays, arrays, strict=True):
            a = np.ascontiguousarray(a, dtype=dtype).reshape(-1)
            if a.size != n:
                raise ValueError(f"array of {a.size} values for a template of {n}")
            out[at : at + n * _SIZES[dtype]] = a.view(np.uint8)
        return out.tobytes()


__all__ = ["FixedLayoutCdr", "serialize_cdr"]
