"""LCM wire types of the project: found by fingerprint, with their `.lcm` text and names.

A message's first 8 bytes are its type's fingerprint, so the type of any recorded message is
known without trusting the channel name; `botlab.codec` turns it into its dataclass.
"""

from __future__ import annotations

import functools
import importlib.resources
from typing import Any

from botlab.codec import REGISTRY, Codec, channel_type_name

LCM_PACKAGE = "lcmtypes"


@functools.cache
def _codecs_by_fingerprint() -> dict[bytes, Codec[Any]]:
    return {c.lcm_type._get_packed_fingerprint(): c for c in REGISTRY.values()}


def codec_of(data: bytes) -> Codec[Any] | None:
    """The codec of the project type whose fingerprint starts `data`, or None."""
    return _codecs_by_fingerprint().get(bytes(data[:8]))


def codec_for_channel(channel: str) -> Codec[Any] | None:
    """The codec the channel table gives `channel`, or None for a channel it does not list."""
    name = channel_type_name(channel)
    return REGISTRY.get(name) if name is not None else None


def codec_named(full_name: str) -> Codec[Any] | None:
    """The codec of `lcmtypes.X` (as `full_name` gives it), or None."""
    package, _, name = full_name.rpartition(".")
    return REGISTRY.get(name) if package == LCM_PACKAGE else None


def full_name(lcm_type: type[Any]) -> str:
    """`lcmtypes.pose2D_t`: the LCM package-qualified name."""
    return f"{LCM_PACKAGE}.{lcm_type.__name__}"


def definition_text(lcm_type: type[Any]) -> str:
    """The `.lcm` source of `lcm_type` (shipped in `lcmtypes/defs/`)."""
    return _definition(lcm_type.__name__)


@functools.cache
def _definition(type_name: str) -> str:
    resource = importlib.resources.files(LCM_PACKAGE) / "defs" / f"{type_name}.lcm"
    return resource.read_text(encoding="utf-8")
