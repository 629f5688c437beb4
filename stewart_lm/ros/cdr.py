"""The CDR bytes of the few message types on the lockstep path, without rclpy's message classes.

A typed rclpy delivery in one process costs ~50 µs here (message construction, conversion, take) and a raw
one ~17 µs: the per-cycle topics are published and taken serialized (``publish(bytes)``, ``raw=True``).
This module writes and reads those bytes: plain little-endian CDR (XCDR1, encapsulation ``00 01 00 00``),
alignment relative to the byte after the encapsulation header, as Fast CDR writes them. What it writes is
rclpy's own serialization byte for byte, but for the alignment padding, which it zeroes and Fast CDR leaves
unwritten (and rclpy's buffer has a few slack bytes after the data, which no reader reads); rclpy, rosbags and
mcap-ros2-support decode it alike (``test/test_cdr.py``).

For a topic whose layout is fixed (the joint names and the array lengths), ``JointStateLayout`` packs and
unpacks with one precompiled ``struct.Struct``; any other JointState (a bad message, another publisher's)
is read by ``decode_joint_state``, which checks every length against the buffer and raises ``CdrError``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE, no options
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_CLOCK = struct.Struct("<4siI")


class CdrError(ValueError):
    """Bytes that are not a valid CDR message of the expected type."""


def _align(offset: int, size: int) -> int:
    """Offset (from the buffer start) rounded up so that offset - 4 is a multiple of size."""
    return offset + (-(offset - 4) % size)


def _string(text: str) -> bytes:
    """A CDR string (after its 4-byte alignment): uint32 length with the NUL, the bytes, NUL."""
    raw = text.encode()
    return _U32.pack(len(raw) + 1) + raw + b"\x00"


def split_ns(ns: int) -> tuple[int, int]:
    """builtin_interfaces/Time (sec, nanosec) of a time in ns."""
    return ns // 1_000_000_000, ns % 1_000_000_000


@dataclass(frozen=True)
class JointStateFields:
    ns: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class _Reader:
    def __init__(self, data: bytes):
        if len(data) < 4 or data[:2] != ENCAPSULATION[:2]:
            raise CdrError(f"not little-endian CDR: header {bytes(data[:4]).hex()}, need {ENCAPSULATION.hex()}")
        self.data, self.at = data, 4

    def take(self, fmt: struct.Struct, align: int):
        at = _align(self.at, align)
        if at + fmt.size > len(self.data):
            raise CdrError(f"message ends at byte {len(self.data)}, field needs bytes {at}..{at + fmt.size}")
        self.at = at + fmt.size
        return fmt.unpack_from(self.data, at)

    def count(self, item: int) -> int:
        (n,) = self.take(_U32, 4)
        if n * item > len(self.data) - self.at:
            raise CdrError(f"sequence of {n} items does not fit the {len(self.data)}-byte message")
        return n

    def string(self) -> str:
        n = self.count(1)
        if n == 0:
            raise CdrError("string without its NUL terminator")
        raw = bytes(self.data[self.at:self.at + n])
        self.at += n
        if raw[-1] != 0:
            raise CdrError("string without its NUL terminator")
        try:
            return raw[:-1].decode()
        except UnicodeDecodeError as exc:
            raise CdrError(f"string is not UTF-8: {exc}") from None

    def doubles(self) -> tuple[float, ...]:
        n = self.count(8)
        return self.take(struct.Struct(f"<{n}d"), 8) if n else ()


def decode_joint_state(data: bytes) -> JointStateFields:
    """Any serialized sensor_msgs/JointState; raises CdrError naming what does not fit."""
    r = _Reader(data)
    sec, nsec = r.take(_STAMP, 4)
    frame = r.string()
    names = tuple(r.string() for _ in range(r.count(4)))
    position, velocity, effort = r.doubles(), r.doubles(), r.doubles()
    return JointStateFields(sec * 1_000_000_000 + nsec, frame, names, position, velocity, effort)


class JointStateLayout:
    """sensor_msgs/JointState with fixed names, frame_id and array lengths, laid out once.

    ``encode(ns, values)`` packs the stamp and the positions, velocities and efforts (concatenated) between
    the constant bytes (frame_id, names, counts, zero padding) with one ``struct.Struct``; ``decode(data)``
    returns (ns, values), or None when the bytes are not of this layout (then ``decode_joint_state`` says
    why). Fast path: the constant bytes are ours exactly (one comparison); else each field is compared
    without its padding, which other writers leave unwritten."""

    def __init__(self, names, n_position: int, n_velocity: int, n_effort: int, frame_id: str = ""):
        self.names, self.counts = tuple(names), (n_position, n_velocity, n_effort)
        template = bytearray(ENCAPSULATION + bytes(8))  # up to the stamp
        fixed = []  # (offset, bytes) that a message of this layout must hold, padding excluded

        def put(raw: bytes, align: int) -> None:
            template.extend(bytes(_align(len(template), align) - len(template)))
            fixed.append((len(template), raw, len(template) + len(raw)))
            template.extend(raw)

        put(_string(frame_id), 4)
        put(_U32.pack(len(self.names)), 4)
        for name in self.names:
            put(_string(name), 4)
        # one struct: stamp, then constant runs ('s') and value blocks ('d') in turn
        fmt, start, first = ["<4siI"], 12, 0
        self._segments = []  # (constant run, None, None) or (None, first value, last value + 1)
        for n in self.counts:
            put(_U32.pack(n), 4)
            if n:
                template.extend(bytes(_align(len(template), 8) - len(template)))
                self._segments += [(bytes(template[start:]), None, None), (None, first, first + n)]
                fmt += [f"{len(template) - start}s", f"{n}d"]
                template.extend(bytes(8 * n))
                start, first = len(template), first + n
        if len(template) > start:
            self._segments.append((bytes(template[start:]), None, None))
            fmt.append(f"{len(template) - start}s")
        self.struct, self.size, self._fixed = struct.Struct("".join(fmt)), len(template), fixed
        # where each constant run and each value block sits among the fields unpack returns
        self._const_fields, self._value_fields, field = [], [], 3
        for const, a, b in self._segments:
            if const is not None:
                self._const_fields.append((field, const))
                field += 1
            else:
                self._value_fields.append((field, field + b - a))
                field += b - a

    def encode(self, ns: int, values) -> bytes:
        args, values = [ENCAPSULATION, *split_ns(ns)], list(values)
        for const, a, b in self._segments:
            if const is not None:
                args.append(const)
            else:
                args.extend(values[a:b])
        return self.struct.pack(*args)

    def decode(self, data: bytes) -> tuple[int, tuple[float, ...]] | None:
        if len(data) < self.size:
            return None
        fields = self.struct.unpack_from(data)
        if fields[0][:2] != ENCAPSULATION[:2]:
            return None
        for at, const in self._const_fields:
            if fields[at] != const:  # not ours byte for byte: compare the fields without the padding
                for offset, raw, end in self._fixed:
                    if data[offset:end] != raw:
                        return None
                break
        values = ()
        for a, b in self._value_fields:
            values += fields[a:b]
        return fields[1] * 1_000_000_000 + fields[2], values


def header_stamp(data: bytes) -> int:
    """The header stamp [ns] of any serialized message that begins with a std_msgs/Header (JointState,
    PoseStamped, Header)."""
    r = _Reader(data)
    sec, nsec = r.take(_STAMP, 4)
    return sec * 1_000_000_000 + nsec


def encode_clock(ns: int) -> bytes:
    """rosgraph_msgs/Clock."""
    return _CLOCK.pack(ENCAPSULATION, *split_ns(ns))


def decode_clock(data: bytes) -> int:
    """rosgraph_msgs/Clock -> [ns] (the same layout as a header's stamp)."""
    return header_stamp(data)


class PoseStampedLayout:
    """geometry_msgs/PoseStamped with a fixed frame_id: stamp, position (x, y, z), orientation (x, y, z, w)."""

    def __init__(self, frame_id: str):
        text = _string(frame_id)  # at offset 12, already 4-aligned
        pad = _align(12 + len(text), 8) - (12 + len(text))
        self.struct = struct.Struct(f"<4siI{len(text) + pad}s7d")
        self.frame = text + b"\x00" * pad

    def encode(self, ns: int, position, quaternion) -> bytes:
        return self.struct.pack(ENCAPSULATION, *split_ns(ns), self.frame, *position, *quaternion)
