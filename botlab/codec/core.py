"""`Codec`: one LCM type ↔ one dataclass, and the registry of all of them."""

from __future__ import annotations

import dataclasses
import enum
import importlib
import io
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

T = TypeVar("T")

US_PER_S = 1_000_000
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1
_FLOAT_BELOW_INT64_MAX = 2.0**63 - 1024  # the largest float64 below 2**63


def s_to_us(t_s: float) -> int:
    """Seconds to integer microseconds (LCM's `utime`), saturated to int64.

    A stamp decoded from the far end of int64 (a hostile or corrupt `utime`) becomes a float that
    rounds one past it; saturating lets the node that got it publish its answer instead of
    raising in the encoder; so does an infinite one. NaN raises ValueError (no time at all is a
    bug, not an input).
    """
    t_us = t_s * US_PER_S
    if t_us != t_us:
        raise ValueError("a NaN time stamp")
    return min(INT64_MAX, round(min(max(t_us, float(INT64_MIN)), 2.0**63)))


def s_to_us_array(times_s: np.ndarray) -> np.ndarray:
    """`s_to_us` for an array (int64; a cast of an out-of-range float would wrap silently)."""
    t_us = np.round(np.asarray(times_s, dtype=np.float64) * US_PER_S)
    if np.isnan(t_us).any():
        raise ValueError("a NaN time stamp")
    return np.clip(t_us, float(INT64_MIN), _FLOAT_BELOW_INT64_MAX).astype(np.int64)


def us_to_s(t_us: int) -> float:
    """Integer microseconds to seconds."""
    return t_us / US_PER_S


@dataclass(frozen=True)
class Codec(Generic[T]):
    """The one pair of converters between an lcm-gen class and its dataclass.

    `decode` / `encode` work on bytes, so a codec is what `botlab.bus.Bus.subscribe` takes as the
    message type: a handler gets the dataclass, never the lcm-gen object.

    Attributes:
        lcm_type: The lcm-gen class (e.g. `lcmtypes.pose2D_t`).
        py_type: The dataclass it becomes.
        to_lcm: Dataclass → lcm-gen object.
        from_lcm: lcm-gen object → dataclass (raises ValueError on values it cannot hold, such
            as an unknown status code).
        unused: Wire fields the dataclass does not keep (sent as 0), e.g. "ticks[2]": the
            MBot's unused third wheel slot.
        fast_decode: Bytes → dataclass without the lcm-gen object, for big messages (None: the
            lcm-gen decoder, then `from_lcm`).
        fast_encode: Dataclass → bytes without the lcm-gen object, for big messages (None:
            `to_lcm`, then the lcm-gen encoder); the same bytes.
    """

    lcm_type: type[Any]
    py_type: type[T]
    to_lcm: Callable[[T], Any]
    from_lcm: Callable[[Any], T]
    unused: tuple[str, ...] = ()
    fast_decode: Callable[[bytes], T] | None = None
    fast_encode: Callable[[T], bytes] | None = None
    _framing: int = dataclasses.field(init=False, repr=False, compare=False)
    """How `decode` checks that the bytes make exactly one message: the message's size in bytes
    (every one of the type has it), FRAMED_BY_READS or READ_EXACTLY."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "_framing", _framing_of(self.lcm_type))

    @property
    def type_name(self) -> str:
        """The LCM type's name, as in `botlab.channels.CHANNELS`."""
        return str(self.lcm_type.__name__)

    def decode(self, data: bytes) -> T:
        """Bytes off the bus → dataclass (ValueError / struct.error for bad bytes)."""
        if self.fast_decode is not None:
            return self.fast_decode(data)
        # lcm-gen ignores trailing bytes and reads a truncated string as a shorter one.
        framing = self._framing
        if framing == FRAMED_BY_READS:
            buf = io.BytesIO(data)
            msg = self.lcm_type.decode(buf)
            whole = buf.tell() == len(data)
        elif framing == READ_EXACTLY:
            buf = _ExactReader(data)
            msg = self.lcm_type.decode(buf)
            # A string that is not UTF-8 is read with replacement characters: refused too.
            whole = buf.tell() == len(data) and len(msg.encode()) == len(data)
        else:
            whole = len(data) == framing
            msg = self.lcm_type.decode(data) if whole else None
        if not whole:
            raise ValueError(f"{self.type_name}: {len(data)} bytes do not make one message")
        return self.from_lcm(msg)

    def encode(self, value: T) -> bytes:
        """Dataclass → bytes for the bus."""
        if self.fast_encode is not None:
            return self.fast_encode(value)
        data: bytes = self.to_lcm(value).encode()
        return data


FRAMED_BY_READS = -1
"""`Codec._framing` of a type of variable size whose every field lcm-gen reads with
`struct.unpack` (which refuses short bytes): the message ends where the decoder stopped."""
READ_EXACTLY = -2
"""`Codec._framing` of a type with a string or byte array, which lcm-gen reads with a bare
`read` (short at the end of the bytes, without a word): read through `_ExactReader`."""


class _ExactReader(io.BytesIO):
    """Bytes that refuse a short read (ValueError), so a cut string is not a shorter one."""

    def read(self, size: int | None = -1, /) -> bytes:
        chunk = super().read(size)
        if size is not None and size >= 0 and len(chunk) != size:
            raise ValueError(f"{size} bytes wanted, {len(chunk)} left")
        return chunk


def _framing_of(lcm_type: type[Any]) -> int:
    """`Codec._framing` for an lcm-gen class (from its `__typenames__` and `__dimensions__`)."""
    fixed = True
    for typename, dims in zip(lcm_type.__typenames__, lcm_type.__dimensions__, strict=True):
        if typename in ("string", "byte"):
            return READ_EXACTLY
        if any(isinstance(d, str) for d in dims or ()):
            fixed = False
        if "." in typename:  # a nested lcm-gen type, e.g. "lcmtypes.pose2D_t"
            package, _, name = typename.rpartition(".")
            nested = _framing_of(getattr(importlib.import_module(package), name))
            if nested == READ_EXACTLY:
                return nested
            fixed = fixed and nested >= 0
    return len(lcm_type().encode()) if fixed else FRAMED_BY_READS


FLOAT32_MAX = 3.4028234663852886e38
"""LCM `float` fields are float32: a larger value cannot be encoded (struct raises)."""
REGISTRY: dict[str, Codec[Any]] = {}
"""Every codec, by LCM type name."""


def register(codec: Codec[T]) -> Codec[T]:
    """Add `codec` to the registry (one per LCM type)."""
    if codec.type_name in REGISTRY:
        raise ValueError(f"a codec for {codec.type_name} is registered already")
    REGISTRY[codec.type_name] = codec
    return codec


def codec_for(type_name: str) -> Codec[Any]:
    """The codec of an LCM type name (KeyError when there is none)."""
    return REGISTRY[type_name]


# -- mirrored types: converters made from the field lists ----------------------------------------

_Convert = Callable[[Any], Any]


def _count_fields(lcm_type: type[Any]) -> dict[str, str]:
    """Array field → the count field that sizes it (from lcm-gen's `__dimensions__`)."""
    counts: dict[str, str] = {}
    for name, dims in zip(lcm_type.__slots__, lcm_type.__dimensions__, strict=True):
        for dim in dims or ():
            if isinstance(dim, str):
                counts[name] = dim
    return counts


def _converters(hint: Any) -> tuple[_Convert, _Convert]:
    """(wire → Python, Python → wire) for one field of type `hint`."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if isinstance(hint, type) and issubclass(hint, enum.IntEnum):
        return hint, int
    if hint in (float, int, bool, str):
        return hint, hint
    if origin is tuple:
        item = args[0]
        if not all(a in (item, Ellipsis) for a in args):
            raise TypeError(f"mixed tuple {hint} cannot mirror an LCM array")
        from_item, to_item = _converters(item)
        return (lambda v: tuple(map(from_item, v))), (lambda v: list(map(to_item, v)))
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        nested = next((c for c in REGISTRY.values() if c.py_type is hint), None)
        if nested is None:
            raise TypeError(f"no codec registered for {hint.__name__} (register it first)")
        return nested.from_lcm, nested.to_lcm
    raise TypeError(f"no LCM mirror for a field of type {hint!r}")


def mirror(
    lcm_type: type[Any],
    py_type: type[T],
    *,
    renames: dict[str, str] | None = None,
) -> Codec[T]:
    """A codec whose converters copy field by field: dataclass field `f` ↔ wire field `f`.

    The dataclass's `t` (s) is the wire's `utime` (µs); `renames` maps other dataclass fields
    to differently named wire fields. Count fields of variable arrays are filled from the
    arrays. Enums, nested registered types and tuples (LCM arrays) convert by the field's type
    hint. Every wire field must have a dataclass field (else TypeError here), so a field added to
    the `.lcm` and to the dataclass needs no converter change.
    """
    renames = dict(renames or {})
    hints = typing.get_type_hints(py_type)
    counts = _count_fields(lcm_type)
    plan: list[tuple[str, str, _Convert, _Convert]] = []
    for f in dataclasses.fields(py_type):  # type: ignore[arg-type]
        wire = "utime" if f.name == "t" else renames.get(f.name, f.name)
        if wire not in lcm_type.__slots__:
            raise TypeError(f"{py_type.__name__}.{f.name}: {lcm_type.__name__} has no {wire!r}")
        if f.name == "t":
            plan.append((f.name, wire, us_to_s, s_to_us))
        else:
            plan.append((f.name, wire, *_converters(hints[f.name])))
    mapped = {wire for _n, wire, _a, _b in plan} | set(counts.values())
    missing = [s for s in lcm_type.__slots__ if s not in mapped]
    if missing:
        raise TypeError(f"{py_type.__name__} has no field for {lcm_type.__name__}.{missing}")

    def to_lcm(value: T) -> Any:
        msg = lcm_type()
        for name, wire, _from_wire, to_wire in plan:
            setattr(msg, wire, to_wire(getattr(value, name)))
        for array, count in counts.items():
            setattr(msg, count, len(getattr(msg, array)))
        return msg

    def from_lcm(msg: Any) -> T:
        return py_type(**{name: from_wire(getattr(msg, wire)) for name, wire, from_wire, _ in plan})

    return register(Codec(lcm_type, py_type, to_lcm, from_lcm))
