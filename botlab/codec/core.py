"""`Codec`: one LCM type ↔ one dataclass, and the registry of all of them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

T = TypeVar("T")

US_PER_S = 1_000_000


def s_to_us(t_s: float) -> int:
    """Seconds to integer microseconds (LCM's `utime`)."""
    return round(t_s * US_PER_S)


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
    """

    lcm_type: type[Any]
    py_type: type[T]
    to_lcm: Callable[[T], Any]
    from_lcm: Callable[[Any], T]
    unused: tuple[str, ...] = ()
    fast_decode: Callable[[bytes], T] | None = None

    @property
    def type_name(self) -> str:
        """The LCM type's name, as in `botlab.channels.CHANNELS`."""
        return str(self.lcm_type.__name__)

    def decode(self, data: bytes) -> T:
        """Bytes off the bus → dataclass (ValueError / struct.error for bad bytes)."""
        if self.fast_decode is not None:
            return self.fast_decode(data)
        msg = self.lcm_type.decode(data)
        # lcm-gen reads a truncated string as a shorter one and ignores trailing bytes.
        if len(msg.encode()) != len(data):
            raise ValueError(f"{self.type_name}: {len(data)} bytes do not make one message")
        return self.from_lcm(msg)

    def encode(self, value: T) -> bytes:
        """Dataclass → bytes for the bus."""
        data: bytes = self.to_lcm(value).encode()
        return data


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
