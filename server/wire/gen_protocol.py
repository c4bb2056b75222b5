"""Generate `docs/ws-protocol.md` and `web/js/protocol.js` from `server/wire/protocol.py`.

Run `python -m server.wire.gen_protocol` (or `make generate`) after changing a frame, a message it
carries (`botlab.messages`, `botlab.types`) or a code (`botlab.codes`); `tests/server/
test_protocol.py` fails while either file differs from what this makes. Both come from the
same walk over the frame dataclasses: their fields, type hints and `Attributes:` docstrings.
"""

from __future__ import annotations

import dataclasses
import enum
import inspect
import sys
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from botlab.jsonable import field_docs, summary, type_hints
from server.wire import protocol
from server.wire.protocol import CLIENT_MESSAGES, SERVER_FRAMES, MapHeader, frame_type

ROOT = Path(__file__).resolve().parents[2]
NONE = type(None)
DOC = ROOT / "docs" / "ws-protocol.md"
JS = ROOT / "web" / "js" / "protocol.js"


# -- the types the frames use -------------------------------------------------------------------


def _named(tp: Any) -> bool:
    return isinstance(tp, type) and (dataclasses.is_dataclass(tp) or issubclass(tp, enum.Enum))


def _children(tp: Any) -> list[Any]:
    """The type arguments and, for a dataclass, its field types."""
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        hints = type_hints(tp)
        return [hints[f.name] for f in _fields(tp)]
    return list(typing.get_args(tp))


def _fields(cls: type) -> list[dataclasses.Field[Any]]:
    return [f for f in dataclasses.fields(cls) if f.metadata.get("json", True)]


def referenced(roots: tuple[type[Any], ...]) -> list[type[Any]]:
    """Every dataclass and enum reachable from `roots` (not the roots), in first-seen order."""
    seen: list[type[Any]] = []
    stack = [child for root in roots for child in reversed(_children(root))]
    while stack:
        tp = stack.pop()
        if _named(tp) and tp not in seen and tp not in roots:
            seen.append(tp)
        if not (_named(tp) and tp in seen[:-1]):
            stack.extend(reversed(_children(tp)))
    return seen


def _is_array(tp: Any) -> bool:
    return tp is np.ndarray or typing.get_origin(tp) is np.ndarray


def _enum_names(tp: type[enum.Enum]) -> list[str]:
    return [m.name.lower() for m in tp]


# -- type names: one walk, two dialects -------------------------------------------------------


@dataclass(frozen=True)
class Dialect:
    """How one output names the JSON of a Python type.

    Attributes:
        scalars: The name of bool, str, int, float (may be null: NaN) and None.
        named: A dataclass's or enum's name (a link in the docs).
        literal: One `Literal` value.
        union: Joins the alternatives of a union (repeats dropped).
        array: A numpy array (floats, null for NaN).
        fixed: A fixed-length tuple, from its item names.
        items: A list or variable tuple, from its item name.
        mapping: A dict with string keys, from its value name.
    """

    scalars: dict[Any, str]
    named: Callable[[type[Any]], str]
    literal: Callable[[Any], str]
    union: str
    array: str
    fixed: Callable[[list[str]], str]
    items: Callable[[str], str]
    mapping: Callable[[str], str]


def type_name(tp: Any, d: Dialect) -> str:
    """The name, in dialect `d`, of what `to_jsonable` makes of a value of type `tp`."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Annotated:
        return type_name(args[0], d)
    if tp in d.scalars:
        return d.scalars[tp]
    if _named(tp):
        return d.named(tp)
    if origin is typing.Literal:
        return d.union.join(d.literal(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        parts = [p for a in args for p in type_name(a, d).split(d.union)]
        return d.union.join(dict.fromkeys(parts))
    if _is_array(tp):
        return d.array
    if origin is tuple and args and args[-1] is not Ellipsis:
        return d.fixed([type_name(a, d) for a in args])
    if origin in (list, tuple):
        return d.items(type_name(args[0], d))
    if origin is dict:
        return d.mapping(type_name(args[1], d))
    raise TypeError(f"no JSON type name for {tp!r}")


JS_TYPES = Dialect(
    scalars={bool: "boolean", str: "string", int: "number", float: "number|null", NONE: "null"},
    named=lambda tp: tp.__name__,
    literal=lambda a: f'"{a}"' if isinstance(a, str) else str(a).lower(),
    union="|",
    array="Array<number|null>",
    fixed=lambda items: f"[{', '.join(items)}]",
    items=lambda item: f"Array<{item}>",
    mapping=lambda value: f"Object<string, {value}>",
)
"""TypeScript, as JSDoc takes it (NaN and infinity arrive as null, so floats may be null)."""
JS_SENT_TYPES = dataclasses.replace(JS_TYPES, scalars={**JS_TYPES.scalars, float: "number"})
"""TypeScript of what a client sends: finite numbers (the server refuses NaN and null)."""

MD_TYPES = Dialect(
    scalars={bool: "bool", str: "string", int: "int", float: "number", NONE: "null"},
    named=lambda tp: f"[{tp.__name__}](#{tp.__name__.lower()})",
    literal=lambda a: f'`"{a}"`',
    union=" \\| ",
    array="[number]",
    fixed=lambda items: f"[{', '.join(items)}]",
    items=lambda item: f"[{item}]",
    mapping=lambda value: f"{{string: {value}}}",
)
"""Readable names for the docs' tables (dataclasses and enums link to their sections)."""


def js_type(tp: Any) -> str:
    return type_name(tp, JS_TYPES)


def md_type(tp: Any) -> str:
    return type_name(tp, MD_TYPES)


def _jsdoc_lines(text: str) -> list[str]:
    return [f" * {line}".rstrip() for line in text.splitlines()]


def _typedef(cls: type[Any]) -> list[str]:
    if issubclass(cls, enum.Enum):
        names = _enum_names(cls)
        union = "|".join(f'"{n}"' for n in names)
        listed = ", ".join(f'"{n}"' for n in names)
        return [
            f"/** {summary(cls)} @typedef {{{union}}} {cls.__name__} */",
            f"export const {_const_name(cls.__name__)} = Object.freeze(/** @type {{const}} */"
            f" ([{listed}]));",
            "",
        ]
    hints, docs = type_hints(cls), field_docs(cls)
    lines = ["/**", *_jsdoc_lines(summary(cls)), f" * @typedef {{Object}} {cls.__name__}"]
    for f in _fields(cls):
        doc = docs.get(f.name, "")
        name = f"[{f.name}]" if _may_leave_out(cls, f) else f.name
        tp = type_name(hints[f.name], JS_SENT_TYPES if cls in CLIENT_MESSAGES else JS_TYPES)
        lines.append(f" * @property {{{tp}}} {name} {doc}".rstrip())
    return [*lines, " */", ""]


def _may_leave_out(cls: type[Any], f: dataclasses.Field[Any]) -> bool:
    """A client message's field with a default (but its `type`): a client may leave it out."""
    has_default = (
        f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
    )
    return cls in CLIENT_MESSAGES and f.name != "type" and has_default


def _const_name(name: str) -> str:
    """`GuidanceState` -> `GUIDANCE_STATES` (the list of its names)."""
    snake = "".join(f"_{c}" if c.isupper() and i else c for i, c in enumerate(name)).upper()
    return f"{snake}S"


def render_js() -> str:
    """The text of `web/js/protocol.js`."""
    roots = (*SERVER_FRAMES, *CLIENT_MESSAGES, MapHeader)
    lines = [
        "// The /ws protocol's types and codes, for the dashboard (JSDoc, checked by tsc).",
        "// Generated by `python -m server.wire.gen_protocol` from server/wire/protocol.py; do not"
        " edit.",
        "",
        f"export const PROTOCOL_VERSION = {protocol.PROTOCOL_VERSION};",
        "",
        "/** Byte 0 of a binary map frame. */",
        "export const MAP_TAG = Object.freeze({ "
        + ", ".join(f"{m.name}: {m.value}" for m in protocol.MapTag)
        + " });",
        "/** Bytes 1 ... 4: the JSON header's length, uint32 little-endian; the header from byte"
        " 5. */",
        f"export const MAP_HEADER_OFFSET = {1 + protocol.MAP_HEADER_LENGTH.size};",
        "",
    ]
    for cls in referenced(roots):
        lines += _typedef(cls)
    for cls in roots:
        lines += _typedef(cls)
    frames = "|".join(c.__name__ for c in SERVER_FRAMES)
    messages = "|".join(c.__name__ for c in CLIENT_MESSAGES)
    lines += [
        f"/** Every server -> client text frame. @typedef {{{frames}}} ServerFrame */",
        f"/** Every client -> server message. @typedef {{{messages}}} ClientMessage */",
        '/** @typedef {ServerFrame["type"]} FrameType */',
        "/**",
        " * Per frame type, a handler of that frame: what a dashboard panel exports.",
        " * @typedef {{ [K in FrameType]?: (frame: Extract<ServerFrame, {type: K}>) => void }}"
        " FrameHandlers",
        " */",
        "",
        "/** The `type` of every server frame. */",
        "export const FRAME_TYPES = Object.freeze(/** @type {const} */ (["
        + ", ".join(f'"{frame_type(c)}"' for c in SERVER_FRAMES)
        + "]));",
        "",
        "/**",
        " * The REST route that takes each client message as its body (the same schema): what the",
        " * dashboard sends when its socket is down. `ping` has none.",
        ' * @type {Readonly<{ [K in ClientMessage["type"]]?: string }>}',
        " */",
        "export const REST_ROUTES = Object.freeze({ "
        + ", ".join(f'{frame_type(c)}: "{c.REST}"' for c in CLIENT_MESSAGES if c.REST)
        + " });",
        "",
    ]
    return "\n".join(lines)


# -- Markdown -----------------------------------------------------------------------------------


def _md_section(cls: type[Any], title: str) -> list[str]:
    doc = inspect.getdoc(cls) or ""
    intro = doc.split("\n\n", 1)
    head = " ".join(intro[0].split())
    rest = intro[1].split("Attributes:", 1)[0].strip() if len(intro) > 1 else ""
    lines = [f"### {title}", "", head, ""]
    if rest:
        lines += [" ".join(rest.split()), ""]
    if issubclass(cls, enum.Enum):
        names = ", ".join(f"`{n}`" for n in _enum_names(cls))
        return [*lines, f"Values: {names}.", ""]
    hints, docs = type_hints(cls), field_docs(cls)
    lines += ["| field | type | meaning |", "|---|---|---|"]
    for f in _fields(cls):
        lines.append(f"| `{f.name}` | {md_type(hints[f.name])} | {docs.get(f.name, '')} |")
    return [*lines, ""]


def render_md() -> str:
    """The text of `docs/ws-protocol.md`."""
    module_doc = inspect.getdoc(protocol) or ""
    lines = [
        f"# `/ws` message protocol (version {protocol.PROTOCOL_VERSION})",
        "",
        "<!-- Generated by `python -m server.wire.gen_protocol` from server/wire/protocol.py; do"
        " not edit. -->",
        "",
        "One websocket per browser (or script) at `ws://HOST:PORT/ws`. Metres, radians and",
        "seconds (`t`: the bot's or sim's clock), REP-103 (x forward, y left, θ CCW), poses in",
        "the map frame. The dashboard's types are generated too: `web/js/protocol.js`.",
        "",
        *"\n\n".join(module_doc.split("\n\n")[2:]).splitlines(),  # past the summary and the
        # paragraph on how these files are generated
        "",
        "## Server → client text frames",
        "",
        "| type | what |",
        "|---|---|",
        *(f"| [`{frame_type(c)}`](#{frame_type(c)}) | {summary(c)} |" for c in SERVER_FRAMES),
        "",
    ]
    for cls in SERVER_FRAMES:
        lines += _md_section(cls, f"`{frame_type(cls)}`")
    lines += [
        "## Server → client binary frames (the map)",
        "",
        "```",
        "byte 0       : tag, 1 = SLAM map, 2 = C-space overlay (MapTag)",
        "bytes 1..4   : header length L, uint32 little-endian",
        "bytes 5..5+L : the header, JSON (MapHeader below)",
        "rest         : zlib stream of the tiles' cells, tile after tile, each row-major",
        "               (row 0 = lowest y): map int8 log-odds, cspace uint8 classes",
        "```",
        "",
        "A late joiner gets a `full` frame of the whole grid first; after that only the tiles",
        "of changed cells are sent (today one: the bounding rectangle of the change). The",
        "C-space overlay is computed by the server from each SLAM map with the planner's",
        "parameters (`server/planning/config.py`; settings `cspace_*` override them) on a",
        "worker thread, and follows its map shortly after.",
        "",
        *_md_section(MapHeader, "MapHeader"),
        "## Client → server messages",
        "",
        "Bad JSON, a binary frame, an unknown `type`, an unknown or bad field (a goal outside",
        "the map, a velocity beyond the server's limits) gets an `error` frame; the connection",
        "stays open. Each message (but `ping`) is also the body of a REST route, with the same",
        "schema (there `type` may be left out): one model per command, for both.",
        "",
    ]
    for cls in CLIENT_MESSAGES:
        section = _md_section(cls, f"`{frame_type(cls)}` (client)")
        if cls.REST:
            section[4:4] = [f"The same over REST: `{cls.REST}`.", ""]
        lines += section
    lines += ["## Types the frames carry", ""]
    for cls in referenced((*SERVER_FRAMES, *CLIENT_MESSAGES, MapHeader)):
        lines += _md_section(cls, cls.__name__)
    lines += [
        "## Slow clients",
        "",
        "Each client has its own outbox. Latest-wins kinds (`pose` per source, `scan`, `path`,",
        "`goal`, `pid`, `motion`, `nodes`, `rates`, `status`, `alerts`, map frames merged into",
        "the next rectangle) replace the unsent older frame of the same kind; the replaced",
        "frames are counted (`ws_dropped`). A client that does not read never slows the LCM",
        "thread, the other clients or the server.",
        "",
    ]
    return "\n".join(lines)


OUTPUTS = {DOC: render_md, JS: render_js}


def main() -> int:
    for path, render in OUTPUTS.items():
        path.write_text(render(), "utf-8")
        sys.stdout.write(f"wrote {path.relative_to(ROOT)}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
