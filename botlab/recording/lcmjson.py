"""LCM messages of any project type, by fingerprint, as JSON and JSON Schema (and back).

Generic over lcm-gen's Python classes (`__slots__`, `__typenames__`, `__dimensions__`), so a
new `.lcm` type needs no code here. This is the one small place the recording tools turn status
messages into JSON; when `botlab.codec` offers a generic dataclass → JSON path (issue 8), this
module should call it instead.

JSON has no NaN or infinity: such floats are written as null and read back as NaN.
"""

from __future__ import annotations

import base64
import functools
import importlib.resources
import math
from collections.abc import Sequence
from typing import Any

import lcmtypes
from botlab.channels import CHANNELS

JsonDict = dict[str, Any]

_INTEGER_TYPES = {"int8_t", "int16_t", "int32_t", "int64_t", "byte"}
_NUMBER_TYPES = {"float", "double"}
LCM_PACKAGE = "lcmtypes"


@functools.cache
def project_types() -> dict[str, type[Any]]:
    """Every lcm-gen class of the project by its short name (`pose2D_t`)."""
    return {
        name: cls
        for name in dir(lcmtypes)
        if isinstance(cls := getattr(lcmtypes, name), type) and hasattr(cls, "__typenames__")
    }


@functools.cache
def _types_by_fingerprint() -> dict[bytes, type[Any]]:
    return {cls._get_packed_fingerprint(): cls for cls in project_types().values()}


def type_of(data: bytes) -> type[Any] | None:
    """The project type whose fingerprint starts `data`, or None."""
    return _types_by_fingerprint().get(bytes(data[:8]))


def type_for_channel(channel: str) -> type[Any] | None:
    """The type the channel table gives `channel`, or None for a channel it does not list."""
    row = next((c for c in CHANNELS if c.name == channel), None)
    return project_types().get(row.type_name) if row is not None else None


def full_name(cls: type[Any]) -> str:
    """`lcmtypes.pose2D_t`: the LCM package-qualified name."""
    return f"{LCM_PACKAGE}.{cls.__name__}"


def definition_text(cls: type[Any]) -> str:
    """The `.lcm` source of `cls` (shipped in `lcmtypes/defs/`)."""
    return _definition(cls.__name__)


@functools.cache
def _definition(type_name: str) -> str:
    resource = importlib.resources.files(LCM_PACKAGE) / "defs" / f"{type_name}.lcm"
    return resource.read_text(encoding="utf-8")


def _field_class(typename: str) -> type[Any] | None:
    return project_types().get(typename.rsplit(".", 1)[-1])


def _scalar_to_json(typename: str, value: Any) -> Any:
    cls = _field_class(typename)
    if cls is not None:
        return to_json(value)
    if typename in _NUMBER_TYPES:
        number = float(value)
        return number if math.isfinite(number) else None
    if typename == "boolean":
        return bool(value)
    if typename == "string":
        return str(value)
    return int(value)


def _value_to_json(typename: str, dims: Sequence[Any] | None, value: Any) -> Any:
    if not dims:
        return _scalar_to_json(typename, value)
    if typename == "byte" and len(dims) == 1:
        return base64.b64encode(bytes(value)).decode("ascii")
    return [_value_to_json(typename, dims[1:], item) for item in value]


def to_json(msg: Any) -> JsonDict:
    """An lcm-gen message as a JSON-able dict (field names as in the `.lcm`)."""
    cls = type(msg)
    return {
        name: _value_to_json(typename, dims, getattr(msg, name))
        for name, typename, dims in zip(
            cls.__slots__, cls.__typenames__, cls.__dimensions__, strict=True
        )
    }


def _scalar_schema(typename: str) -> JsonDict:
    cls = _field_class(typename)
    if cls is not None:
        return _object_schema(cls)
    if typename in _NUMBER_TYPES:
        return {"type": ["number", "null"]}
    if typename == "boolean":
        return {"type": "boolean"}
    if typename == "string":
        return {"type": "string"}
    if typename in _INTEGER_TYPES:
        return {"type": "integer"}
    raise ValueError(f"unknown LCM type {typename!r}")


def _value_schema(typename: str, dims: Sequence[Any] | None) -> JsonDict:
    if not dims:
        return _scalar_schema(typename)
    if typename == "byte" and len(dims) == 1:
        return {"type": "string", "contentEncoding": "base64"}
    schema: JsonDict = {"type": "array", "items": _value_schema(typename, dims[1:])}
    if isinstance(dims[0], int):
        schema["minItems"] = schema["maxItems"] = dims[0]
    return schema


def _object_schema(cls: type[Any]) -> JsonDict:
    properties = {
        name: _value_schema(typename, dims)
        for name, typename, dims in zip(
            cls.__slots__, cls.__typenames__, cls.__dimensions__, strict=True
        )
    }
    return {
        "type": "object",
        "properties": properties,
        "required": list(cls.__slots__),
        "additionalProperties": False,
    }


def json_schema(cls: type[Any]) -> JsonDict:
    """The JSON Schema of `to_json(cls())`, titled with the LCM name (`lcmtypes.pose2D_t`)."""
    return _json_schema(cls.__name__)


@functools.cache
def _json_schema(type_name: str) -> JsonDict:
    cls = project_types()[type_name]
    doc = (cls.__doc__ or "").strip()
    return {"title": full_name(cls), "description": doc, **_object_schema(cls)}


def _scalar_from_json(typename: str, value: Any) -> Any:
    cls = _field_class(typename)
    if cls is not None:
        return from_json(cls, value)
    if typename in _NUMBER_TYPES:
        return math.nan if value is None else float(value)
    if typename == "boolean":
        return bool(value)
    if typename == "string":
        return str(value)
    return int(value)


def _value_from_json(typename: str, dims: Sequence[Any] | None, value: Any) -> Any:
    if not dims:
        return _scalar_from_json(typename, value)
    if typename == "byte" and len(dims) == 1:
        return base64.b64decode(value)
    if not isinstance(value, list):
        raise ValueError(f"expected a list, got {type(value).__name__}")
    return [_value_from_json(typename, dims[1:], item) for item in value]


def from_json(cls: type[Any], value: JsonDict) -> Any:
    """The inverse of `to_json`: a dict back to an lcm-gen message of type `cls`.

    Raises:
        ValueError: when a field is missing or has the wrong shape.
    """
    if not isinstance(value, dict):
        raise ValueError(f"{cls.__name__}: expected an object")
    msg = cls()
    for name, typename, dims in zip(
        cls.__slots__, cls.__typenames__, cls.__dimensions__, strict=True
    ):
        if name not in value:
            raise ValueError(f"{cls.__name__}: field {name!r} missing")
        try:
            setattr(msg, name, _value_from_json(typename, dims, value[name]))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{cls.__name__}.{name}: {exc}") from exc
    return msg
