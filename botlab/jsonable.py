"""Dataclasses → JSON, and their JSON Schema: the one generic path for every JSON the project
sends (websocket frames, REST bodies built from messages, MCAP JSON channels).

Rules, the same everywhere:
- a dataclass is an object of its fields (a field with `metadata={"json": False}` is left out);
- an enum is its member name in lower case (`GuidanceState.WAITING_POSE` → "waiting_pose");
- a float keeps 7 significant digits (what a float32 from LCM holds), or µs resolution when it
  is 10⁶ or more (time stamps in seconds); a non-finite float (NaN, ±inf) is null;
- a field with `metadata={"digits": n}` (floats and arrays of them) is rounded to n decimals;
- numpy arrays and tuples are arrays.

Field descriptions for the schema come from the dataclass's Google-style `Attributes:` section.
Pure: no I/O.
"""

from __future__ import annotations

import dataclasses
import enum
import inspect
import math
import re
import types
import typing
from collections.abc import Mapping
from typing import Any

import numpy as np

_BIG = 1e6
ARRAY_DIGITS = 6
"""Decimals of numpy array elements without a `digits` field option."""


def round_float(value: float, digits: int | None = None) -> float | None:
    """One float as JSON carries it (None for NaN / inf)."""
    v = float(value)
    if not math.isfinite(v):
        return None
    if digits is not None:
        return round(v, digits)
    if abs(v) >= _BIG:
        return round(v, 6)
    return float(f"{v:.7g}")


_PLAIN = frozenset({int, str, bool, type(None)})
_FIELD_PLANS: dict[type, tuple[tuple[str, int | None], ...]] = {}
"""Per dataclass seen, its JSON fields and their `digits` (the same every time: fields are
fixed when the class is made)."""


def to_jsonable(value: Any, digits: int | None = None) -> Any:
    """`value` as plain JSON types (dict, list, str, int, float, bool, None), by the rules above."""
    kind = type(value)
    if kind is float:  # the common cases first (websocket frames are mostly floats)
        return round_float(value, digits)
    if kind in _PLAIN:
        return value
    if kind in _FIELD_PLANS:
        return {name: to_jsonable(getattr(value, name), d) for name, d in _FIELD_PLANS[kind]}
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, enum.Enum):
        return value.name.lower()
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return round_float(value, digits)
    if isinstance(value, np.ndarray):
        return _array(value, digits)
    if isinstance(value, np.generic):
        return to_jsonable(value.item(), digits)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        _FIELD_PLANS[kind] = tuple(
            (f.name, f.metadata.get("digits"))
            for f in dataclasses.fields(value)
            if f.metadata.get("json", True)
        )
        return to_jsonable(value, digits)
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v, digits) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v, digits) for v in value]
    raise TypeError(f"no JSON for {type(value).__name__}")


def _array(values: np.ndarray[Any, Any], digits: int | None) -> list[Any]:
    if values.dtype.kind in "iub":
        out: list[Any] = values.tolist()
        return out
    arr = np.asarray(values, dtype=np.float64)
    rounded = np.round(arr, ARRAY_DIGITS if digits is None else digits)
    if np.isfinite(rounded).all():
        clean: list[Any] = rounded.tolist()
        return clean
    return [None if not math.isfinite(v) else v for v in rounded.tolist()]


# -- descriptions --------------------------------------------------------------------------------

_ITEM = re.compile(r"^(\w+)(?:\s*\([^)]*\))?:\s*(.*)$")


def field_docs(cls: type) -> dict[str, str]:
    """Field name → description, from the `Attributes:` section of the class docstring."""
    docs: dict[str, str] = {}
    in_section, current = False, None
    for line in (inspect.getdoc(cls) or "").splitlines():
        stripped = line.strip()
        if stripped and not line.startswith(" "):
            in_section, current = stripped == "Attributes:", None
            continue
        if not in_section or not stripped:
            continue
        item = _ITEM.match(stripped)
        if item and len(line) - len(line.lstrip()) == 4:
            current = item.group(1)
            docs[current] = item.group(2)
        elif current is not None:
            docs[current] = f"{docs[current]} {stripped}"
    return docs


def summary(cls: type) -> str:
    """The first paragraph of a class docstring, on one line."""
    doc = inspect.getdoc(cls) or ""
    return " ".join(doc.split("\n\n", 1)[0].split())


# -- schema --------------------------------------------------------------------------------------


def type_hints(cls: type) -> dict[str, Any]:
    """A dataclass's resolved field types (its module's names, `Annotated` kept)."""
    return typing.get_type_hints(cls, include_extras=True)


def json_schema(tp: Any) -> dict[str, Any]:
    """A JSON Schema (2020-12) of what `to_jsonable` makes of values of type `tp`.

    Dataclasses and enums go in `$defs` by class name.
    """
    defs: dict[str, Any] = {}
    root = _schema(tp, defs)
    if defs:
        root = {**root, "$defs": dict(sorted(defs.items()))}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **root}


_NUMBER = {"type": ["number", "null"]}


def _schema(tp: Any, defs: dict[str, Any]) -> dict[str, Any]:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is typing.Annotated:
        return _schema(args[0], defs)
    if tp is type(None) or tp is None:
        return {"type": "null"}
    if tp is Any:
        return {}
    if tp is bool:
        return {"type": "boolean"}
    if tp is str:
        return {"type": "string"}
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return _ref(tp, defs, lambda: {"type": "string", "enum": [m.name.lower() for m in tp]})
    if tp is int:
        return {"type": "integer"}
    if tp is float:
        return dict(_NUMBER)
    if origin is typing.Literal:
        return {"enum": list(args)} if len(args) > 1 else {"const": args[0]}
    if origin in (typing.Union, types.UnionType):
        return {"anyOf": [_schema(a, defs) for a in args]}
    if origin is np.ndarray or tp is np.ndarray:
        return _number_array(defs)
    if origin in (list, tuple) or tp in (list, tuple):
        return _sequence(origin or tp, args, defs)
    if origin in (dict, Mapping) or tp is dict:
        value = _schema(args[1], defs) if len(args) == 2 else {}
        return {"type": "object", "additionalProperties": value}
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _ref(tp, defs, lambda: dataclass_schema(tp, defs))
    raise TypeError(f"no JSON schema for {tp!r}")


def _number_array(defs: dict[str, Any]) -> dict[str, Any]:
    """A numpy array: numbers (null for NaN), nested one list per dimension."""
    ref = {"$ref": "#/$defs/NumberArray"}
    defs["NumberArray"] = {"type": "array", "items": {"anyOf": [dict(_NUMBER), ref]}}
    return ref


def _sequence(origin: Any, args: tuple[Any, ...], defs: dict[str, Any]) -> dict[str, Any]:
    if origin is tuple and args and args[-1] is not Ellipsis:
        items = [_schema(a, defs) for a in args]
        return {
            "type": "array",
            "prefixItems": items,
            "minItems": len(items),
            "maxItems": len(items),
        }
    item = _schema(args[0], defs) if args else {}
    return {"type": "array", "items": item}


def _ref(
    tp: type, defs: dict[str, Any], build: typing.Callable[[], dict[str, Any]]
) -> dict[str, Any]:
    name = tp.__name__
    if name not in defs:
        defs[name] = {}  # placeholder: recursive types refer to it while it is built
        defs[name] = build()
    return {"$ref": f"#/$defs/{name}"}


def dataclass_schema(cls: type, defs: dict[str, Any]) -> dict[str, Any]:
    """The object schema of one dataclass (its nested types go in `defs`)."""
    hints = type_hints(cls)
    docs = field_docs(cls)
    properties: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if not f.metadata.get("json", True):
            continue
        prop = _schema(hints[f.name], defs)
        if f.name in docs:
            prop = {**prop, "description": docs[f.name]}
        properties[f.name] = prop
    schema: dict[str, Any] = {
        "type": "object",
        "properties": properties,
        "required": list(properties),
        "additionalProperties": False,
    }
    text = summary(cls)
    return {"title": cls.__name__, "description": text, **schema} if text else schema


# -- back from JSON --------------------------------------------------------------------------------


def from_jsonable(tp: Any, value: Any) -> Any:
    """The inverse of `to_jsonable` for values of type `tp` (a dataclass, enum, scalar, ...).

    Enums come back from their lower-case names, null floats as NaN, arrays as tuples or numpy
    arrays as the type says; dataclass fields left out of the JSON take their defaults.

    Raises:
        ValueError: when `value` does not have the shape `tp` asks for.
    """
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Annotated:
        return from_jsonable(args[0], value)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        return _from_union(args, value)
    if origin is typing.Literal:
        if value not in args:
            raise ValueError(f"{value!r} is not one of {args}")
        return value
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return _from_enum(tp, value)
    if tp in (bool, str, int, float) or tp is type(None):
        return _from_scalar(tp, value)
    if origin is np.ndarray or tp is np.ndarray:
        return _from_array(args, value)
    if origin in (list, tuple) or tp in (list, tuple):
        return _from_sequence(origin or tp, args, value)
    if origin in (dict, Mapping) or tp is dict:
        if not isinstance(value, dict):
            raise ValueError(f"expected an object, got {type(value).__name__}")
        item = args[1] if len(args) == 2 else Any
        return {k: from_jsonable(item, v) for k, v in value.items()}
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return _from_dataclass(tp, value)
    raise TypeError(f"no JSON reading for {tp!r}")


def _from_union(args: tuple[Any, ...], value: Any) -> Any:
    if value is None and type(None) in args:
        return None
    for arg in args:
        if arg is type(None):
            continue
        try:
            return from_jsonable(arg, value)
        except (ValueError, TypeError):
            continue
    raise ValueError(f"{value!r} fits none of {args}")


def _from_enum(tp: type[enum.Enum], value: Any) -> enum.Enum:
    if not isinstance(value, str) or value.upper() not in tp.__members__:
        raise ValueError(f"{value!r} is not a {tp.__name__}")
    return tp[value.upper()]


def _from_scalar(tp: Any, value: Any) -> Any:
    if tp is float:
        if value is None:
            return math.nan
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"expected a number, got {value!r}")
        return float(value)
    if tp is int and (isinstance(value, bool) or not isinstance(value, int)):
        raise ValueError(f"expected an integer, got {value!r}")
    if tp is not int and not isinstance(value, tp):
        raise ValueError(f"expected {tp.__name__}, got {value!r}")
    return value


def _from_array(args: tuple[Any, ...], value: Any) -> np.ndarray[Any, Any]:
    dtype_args = typing.get_args(args[1]) if len(args) == 2 else ()
    dtype = dtype_args[0] if dtype_args else np.float64
    if not isinstance(value, list):
        raise ValueError(f"expected an array, got {type(value).__name__}")
    if np.issubdtype(dtype, np.floating):
        return np.asarray(_nulls_to_nan(value), dtype=dtype)
    return np.asarray(value, dtype=dtype)


def _nulls_to_nan(value: Any) -> Any:
    if isinstance(value, list):
        return [_nulls_to_nan(v) for v in value]
    return math.nan if value is None else value


def _from_sequence(origin: Any, args: tuple[Any, ...], value: Any) -> Any:
    if not isinstance(value, list):
        raise ValueError(f"expected an array, got {type(value).__name__}")
    if origin is tuple and args and args[-1] is not Ellipsis:
        if len(args) != len(value):
            raise ValueError(f"expected {len(args)} items, got {len(value)}")
        return tuple(from_jsonable(a, v) for a, v in zip(args, value, strict=True))
    items = [from_jsonable(args[0] if args else Any, v) for v in value]
    return tuple(items) if origin is tuple else items


def _from_dataclass(cls: type, value: Any) -> Any:
    if not isinstance(value, dict):
        raise ValueError(f"{cls.__name__}: expected an object, got {type(value).__name__}")
    hints = type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = set(value) - known
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown fields {sorted(unknown)}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in value:
            continue
        try:
            kwargs[f.name] = from_jsonable(hints[f.name], value[f.name])
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{cls.__name__}.{f.name}: {exc}") from exc
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ValueError(f"{cls.__name__}: {exc}") from exc
