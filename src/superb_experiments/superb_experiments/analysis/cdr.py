"""Decode ROS 2 CDR messages straight from their bytes into numpy views (numpy only, no ROS).

A bag holds every message as its serialized CDR bytes (XCDR1, little endian: a 4-byte
encapsulation header ``00 01 00 00`` then the payload; every primitive is aligned to its size,
at most 8, counted from the start of the payload). rosbags' deserializer turns each message into
a tree of Python objects; for the 10 kHz load-cell blocks that is most of the cost of reading a
bag. :class:`MessageLayout` computes the byte layout of a message type once from its field
definitions (the ``.msg`` fields, nested messages flattened) and then decodes a message with a
handful of ``struct`` and ``numpy.frombuffer`` calls: scalars as Python numbers, strings as
``str``, primitive sequences and arrays as read-only numpy views of the message bytes (no copy).

Supported: primitives, strings, fixed arrays and sequences of primitives, sequences of strings,
nested messages (not in arrays or sequences). Anything else is :class:`UnsupportedLayout`, and
the caller falls back to a full deserializer. Malformed bytes raise :class:`CdrError`.
"""

from __future__ import annotations

import struct
from collections import namedtuple
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["CdrError", "Field", "MessageLayout", "UnsupportedLayout"]

#: (struct format, size) of the ROS 2 primitive types.
PRIMITIVES: dict[str, tuple[str, int]] = {
    "bool": ("?", 1), "byte": ("B", 1), "char": ("B", 1), "octet": ("B", 1),
    "int8": ("b", 1), "uint8": ("B", 1), "int16": ("h", 2), "uint16": ("H", 2),
    "int32": ("i", 4), "uint32": ("I", 4), "int64": ("q", 8), "uint64": ("Q", 8),
    "float32": ("f", 4), "float64": ("d", 8),
}
_DTYPES = {name: np.dtype("<" + fmt) for name, (fmt, _size) in PRIMITIVES.items()}
_U32 = struct.Struct("<I")
_ENCAPSULATION_LE = b"\x00\x01"


class CdrError(ValueError):
    """The bytes are not a valid CDR message of the layout's type (``index``: which of a batch)."""

    def __init__(self, message: str, index: int | None = None) -> None:
        super().__init__(message)
        self.index = index


class UnsupportedLayout(TypeError):
    """The message type uses a construct this decoder does not handle."""


@dataclass(frozen=True)
class Field:
    """One field of a message definition.

    ``kind``: ``base`` (primitive or ``string``), ``message`` (nested: ``fields``), ``array``
    (fixed ``length``) or ``sequence`` (of ``base`` primitives or strings).
    """

    name: str
    kind: str
    base: str = ""
    length: int = 0
    fields: tuple[Field, ...] = ()


# A compiled step of the decoder: (op, argument). Ops: scalars (a run of primitives, one struct
# per start alignment), string, sequence, array, strings (sequence of strings).
_Step = tuple[str, Any]
#: Where a decoded message keeps its variable parts (payload offsets), so that a batch of
#: messages of the same shape can be checked and sliced column-wise: per leaf (offset, count).
_Shape = list[tuple[int, int]]


def _align(pos: int, size: int) -> int:
    return (pos + size - 1) & -size


class MessageLayout:
    """Byte layout of one message type and a decoder for it.

    ``decode(raw)`` returns the message as nested namedtuples with the attribute names of the
    definition (``msg.header.stamp.sec``, ``msg.fx``), ``decode_flat(raw)`` the leaf values in
    definition order (``leaf_names`` gives their dotted names), ``decode_many(raws)`` a list of
    messages, decoded column-wise for the messages that share one shape (same byte length, same
    sequence lengths, same strings: the usual case of a topic), one by one for the rest.
    """

    def __init__(self, name: str, fields: Sequence[Field]) -> None:
        self.name = name
        self.fields = tuple(fields)
        self.leaf_names: list[str] = []
        self._leaf_kinds: list[tuple[str, Any]] = []  # (op, dtype or base) per leaf
        self._steps: list[_Step] = []
        self._pending: list[tuple[str, str]] = []  # scalars of the current run (name, base)
        self._compile(self.fields, "")
        self._close_run()
        counter = iter(range(len(self.leaf_names)))
        self._build_cols = self._column_builder(name.rsplit("/", 1)[-1], self.fields, counter)

    # ------------------------------------------------------------------ compile
    def _compile(self, fields: Sequence[Field], prefix: str) -> None:
        for f in fields:
            path = prefix + f.name
            if f.kind == "message":
                self._compile(f.fields, path + ".")
                continue
            if f.kind == "base" and f.base in PRIMITIVES:
                self._pending.append((path, f.base))
                self.leaf_names.append(path)
                self._leaf_kinds.append(("scalar", f.base))
                continue
            self._close_run()
            self.leaf_names.append(path)
            if f.kind == "base" and f.base == "string":
                self._steps.append(("string", None))
                self._leaf_kinds.append(("string", None))
            elif f.kind in ("sequence", "array") and f.base in PRIMITIVES:
                size = PRIMITIVES[f.base][1]
                self._steps.append((f.kind, (_DTYPES[f.base], size, f.length)))
                self._leaf_kinds.append(("array", _DTYPES[f.base]))
            elif f.kind == "sequence" and f.base == "string":
                self._steps.append(("strings", None))
                self._leaf_kinds.append(("strings", None))
            else:
                raise UnsupportedLayout(f"{self.name}: field {path} ({f.kind} of "
                                        f"{f.base or 'messages'}) is not supported")

    def _close_run(self) -> None:
        """Turn the pending run of primitives into one struct per start alignment (pos % 8)."""
        if not self._pending:
            return
        variants = []
        for start in range(8):
            pos, fmt, offsets = start, "<", []
            for _name, base in self._pending:
                code, size = PRIMITIVES[base]
                pad = _align(pos, size) - pos
                fmt += "x" * pad + code
                offsets.append(pos + pad - start)
                pos += pad + size
            variants.append((struct.Struct(fmt), pos - start, offsets))
        self._steps.append(("scalars", variants))
        self._pending = []

    def _column_builder(self, name: str, fields: Sequence[Field],
                        counter: Any) -> Callable[[list[list[Any]]], list[Any]]:
        """Columns of leaf values (one list per leaf) -> list of nested namedtuples."""
        cls = namedtuple(name, [f.name for f in fields])  # type: ignore[misc]
        parts: list[Any] = []
        for f in fields:
            if f.kind == "message":
                sub = f.base.rsplit("/", 1)[-1] or f.name
                parts.append(self._column_builder(sub, f.fields, counter))
            else:
                parts.append(next(counter))

        def build(cols: list[list[Any]]) -> list[Any]:
            return list(map(cls, *(cols[p] if isinstance(p, int) else p(cols) for p in parts)))

        return build

    # ------------------------------------------------------------------ decode one
    def decode_flat(self, raw: bytes | memoryview, shape: _Shape | None = None) -> list[Any]:
        """Leaf values in definition order; arrays are read-only views of ``raw``.

        With ``shape`` (a list), the payload offset and count of every leaf is appended to it.
        """
        if raw[:2] != _ENCAPSULATION_LE:
            raise CdrError(f"{self.name}: not little-endian CDR (encapsulation "
                           f"{bytes(raw[:4]).hex()})")
        end = len(raw)
        pos = 0          # payload offset (alignment is relative to the payload)
        out: list[Any] = []
        try:
            for op, arg in self._steps:
                if op == "scalars":
                    st, size, offsets = arg[pos & 7]
                    out.extend(st.unpack_from(raw, 4 + pos))
                    if shape is not None:
                        shape.extend((pos + o, 1) for o in offsets)
                    pos += size
                    continue
                if op == "array":
                    dtype, size, n = arg
                    head = pos
                else:
                    pos = _align(pos, 4)
                    head = pos
                    (n,) = _U32.unpack_from(raw, 4 + pos)
                    pos += 4
                if op == "string":
                    pos = self._string(raw, pos, n, end, out)
                elif op == "strings":
                    names: list[str] = []
                    for _ in range(n):
                        pos = _align(pos, 4)
                        (m,) = _U32.unpack_from(raw, 4 + pos)
                        pos = self._string(raw, pos + 4, m, end, names)
                    out.append(names)
                else:
                    dtype, size, _fixed = arg
                    if n:
                        pos = _align(pos, size)
                    stop = pos + n * size
                    if 4 + stop > end:
                        raise CdrError(f"{self.name}: {n} elements at payload offset {pos} "
                                       f"overrun the message ({end} bytes)")
                    out.append(np.frombuffer(raw, dtype, n, 4 + pos))
                    if shape is not None:  # count field (or array start) .. data start
                        shape.append((head, pos))
                    pos = stop
                    continue
                if shape is not None:  # strings: the whole region, compared bytewise
                    shape.append((head, pos))
        except struct.error as err:
            raise CdrError(f"{self.name}: message truncated at payload offset {pos} "
                           f"({end} bytes): {err}") from err
        return out

    def _string(self, raw: bytes | memoryview, pos: int, n: int, end: int,
                out: list[Any]) -> int:
        """Append the string of ``n`` bytes (NUL included) at payload ``pos``; new position."""
        stop = pos + n
        if n < 1 or 4 + stop > end or raw[3 + stop] != 0:
            raise CdrError(f"{self.name}: invalid string of length {n} at payload offset {pos}")
        out.append(bytes(raw[4 + pos: 3 + stop]).decode())
        return stop

    def decode(self, raw: bytes | memoryview) -> Any:
        """The message as nested namedtuples with the definition's attribute names."""
        return self._build_cols([[v] for v in self.decode_flat(raw)])[0]

    # ------------------------------------------------------------------ decode many
    def decode_many(self, raws: Sequence[bytes]) -> list[Any]:
        """Decode ``raws`` (in order) as :meth:`decode` does, column-wise where shapes agree.

        A :class:`CdrError` carries the ``index`` of the offending message.
        """
        out: list[Any] = [None] * len(raws)
        by_len: dict[int, list[int]] = {}
        for i, raw in enumerate(raws):
            by_len.setdefault(len(raw), []).append(i)
        for idx in by_len.values():
            rest = self._decode_same_length(raws, idx, out) if len(idx) > 2 else idx
            for i in rest:
                try:
                    out[i] = self.decode(raws[i])
                except CdrError as err:
                    raise CdrError(str(err), index=i) from err
        return out

    def _decode_same_length(self, raws: Sequence[bytes], idx: list[int],
                            out: list[Any]) -> list[int]:
        """Column-wise decode of the messages ``idx`` (same byte length) that have the shape of
        the first one; returns the indices left to decode one by one."""
        shape: _Shape = []
        try:
            first = self.decode_flat(raws[idx[0]], shape)
        except CdrError:
            return idx
        buf = np.frombuffer(b"".join([raws[i] for i in idx]), np.uint8)
        rows = buf.reshape(len(idx), -1)
        body = rows[:, 4:]
        same = (rows[:, :4] == rows[0, :4]).all(axis=1)
        for (kind, _arg), (off, cnt) in zip(self._leaf_kinds, shape, strict=True):
            if kind != "scalar":  # counts and strings must equal the first message's
                same &= (body[:, off:cnt] == body[0, off:cnt]).all(axis=1)
        # views of the joined bytes when every row has the first one's shape (the usual case)
        ok = np.flatnonzero(same)
        sel: Any = slice(None) if ok.size == same.size else ok
        cols: list[list[Any]] = []
        for (kind, arg), (off, cnt), val in zip(self._leaf_kinds, shape, first, strict=True):
            if kind == "scalar":
                dt = _DTYPES[arg]
                col = body[sel, off: off + dt.itemsize].view(dt)[:, 0]
                cols.append((col != 0).tolist() if arg == "bool" else col.tolist())
            elif kind == "array":
                n = len(val)
                block = body[sel, cnt: cnt + n * arg.itemsize].view(arg)
                block.flags.writeable = False
                cols.append(list(block))
            else:  # one string (or list of them) shared by every row; copies of a list
                cols.append([val] * ok.size if kind == "string"
                            else [list(val) for _ in range(ok.size)])
        for i, msg in zip(ok.tolist(), self._build_cols(cols), strict=True):
            out[idx[i]] = msg
        return [idx[i] for i in np.flatnonzero(~same).tolist()]
