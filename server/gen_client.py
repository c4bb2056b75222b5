"""Generate `web/js/rest.js`, the dashboard's REST client, from the app's OpenAPI document.

Run `python -m server.gen_client` (or `make generate`) after changing a route or a model;
`tests/server/test_rest_client.py` fails while the file differs from what this makes, and `tsc`
(`make test`) checks every call the dashboard makes against it. One function per operation
that answers JSON (or nothing), named after its route function (`post_goal` -> `postGoal`),
with its path parameters, query and body typed and its answer typed; one JSDoc type per model
of the document. The models that are the websocket's client messages are the protocol's own
types (`web/js/protocol.js`): one schema for both.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import Any

from server.app import ROUTERS, create_app
from server.core.config import Settings
from server.wire.protocol import CLIENT_MESSAGES

ROOT = Path(__file__).resolve().parents[1]
JS = ROOT / "web" / "js" / "rest.js"
REF = "#/components/schemas/"
SHARED = {cls.__name__ for cls in CLIENT_MESSAGES}
"""Models typed by `web/js/protocol.js` (the websocket's client messages)."""


def openapi() -> dict[str, Any]:
    """The OpenAPI document of the app (the settings change none of it)."""
    document: dict[str, Any] = create_app(Settings()).openapi()
    return document


def js_type(schema: dict[str, Any]) -> str:
    """The TypeScript (JSDoc) type of what a JSON schema admits."""
    if "$ref" in schema:
        return str(schema["$ref"]).removeprefix(REF)
    if "const" in schema:
        return json.dumps(schema["const"])
    if "enum" in schema:
        return "|".join(json.dumps(v) for v in schema["enum"])
    for key in ("anyOf", "oneOf"):
        if key in schema:
            return "|".join(dict.fromkeys(js_type(s) for s in schema[key]))
    kind = schema.get("type")
    if isinstance(kind, list):
        return "|".join(js_type({**schema, "type": k}) for k in kind)
    if kind in ("number", "integer"):
        return "number"
    if kind in ("string", "boolean", "null"):
        return str(kind)
    if kind == "array":
        if "prefixItems" in schema:
            return f"[{', '.join(js_type(s) for s in schema['prefixItems'])}]"
        return f"Array<{js_type(schema.get('items', {}))}>"
    if kind == "object" or "properties" in schema:
        return _object_type(schema)
    return "any"


def _object_type(schema: dict[str, Any]) -> str:
    properties = schema.get("properties")
    if not properties:
        extra = schema.get("additionalProperties", True)
        value = "any" if extra in (True, {}) else js_type(extra)
        return f"Object<string, {value}>"
    required = set(schema.get("required", []))
    fields = [
        f"{name}{'' if name in required else '?'}: {js_type(sub)}"
        for name, sub in properties.items()
    ]
    return "{" + ", ".join(fields) + "}"


def _comment(text: str) -> str:
    return " ".join(text.split()).replace("*/", "* /")


def _typedef(name: str, schema: dict[str, Any]) -> list[str]:
    if name in SHARED:
        return [f'/** @typedef {{import("./protocol.js").{name}}} {name} */']
    lines = ["/**"]
    if schema.get("description"):
        lines.append(f" * {_comment(schema['description'])}")
    properties = schema.get("properties")
    if schema.get("type") != "object" or not properties:
        return [*lines, f" * @typedef {{{js_type(schema)}}} {name}", " */"]
    lines.append(f" * @typedef {{Object}} {name}")
    required = set(schema.get("required", []))
    for field, sub in properties.items():
        shown = field if field in required else f"[{field}]"
        doc = _comment(sub.get("description", ""))
        lines.append(f" * @property {{{js_type(sub)}}} {shown} {doc}".rstrip())
    return [*lines, " */"]


def _camel(name: str) -> str:
    head, *rest = name.split("_")
    return head + "".join(part[:1].upper() + part[1:] for part in rest)


def function_names() -> dict[tuple[str, str], str]:
    """(METHOD, path) -> the function's name: its route function's, camelCased; a name that two
    routers use gets its router's module name in front (`slamRunsListRuns`)."""
    routes = [
        (module.__name__.rsplit(".", 1)[-1], method, f"/api{route.path}", route.name)
        for module in ROUTERS
        for route in module.router.routes
        for method in sorted(getattr(route, "methods", ()))
    ]
    counts: dict[str, int] = {}
    for _module, _method, _path, name in routes:
        counts[name] = counts.get(name, 0) + 1
    return {
        (method, path): _camel(name if counts[name] == 1 else f"{module}_{name}")
        for module, method, path, name in routes
    }


def _answer(operation: dict[str, Any]) -> str | None:
    """The type of a success answer: JSON's, "null" for none, None when it is not JSON."""
    for status, response in operation.get("responses", {}).items():
        if not status.startswith("2"):
            continue
        content = response.get("content")
        if not content:
            return "null"
        if "application/json" in content:
            return js_type(content["application/json"].get("schema", {}))
        return None
    return "null"


def _operation(method: str, path: str, operation: dict[str, Any], name: str) -> list[str]:
    answer = _answer(operation)
    if answer is None:
        return []  # an image, a file, CSV: the dashboard links to its URL
    params = operation.get("parameters", [])
    in_path = [p for p in params if p["in"] == "path"]
    in_query = [p for p in params if p["in"] == "query"]
    lines = ["/**", f" * `{method} {path}`: {_comment(operation.get('summary', ''))}."]
    if operation.get("description"):
        lines.append(f" * {_comment(operation['description'])}")
    args, url = [], path
    for p in in_path:
        lines.append(f" * @param {{{js_type(p['schema'])}}} {p['name']}")
        args.append(p["name"])
        url = url.replace(f"{{{p['name']}}}", f"${{encodeURIComponent({p['name']})}}")
    body = operation.get("requestBody")
    if body is not None:
        schema = body["content"]["application/json"]["schema"]
        shown = "body" if body.get("required") else "[body]"
        lines.append(f" * @param {{{js_type(schema)}}} {shown}")
        args.append("body")
    if in_query:
        fields = ", ".join(
            f"{p['name']}{'' if p.get('required') else '?'}: {js_type(p['schema'])}"
            for p in in_query
        )
        shown = "query" if any(p.get("required") for p in in_query) else "[query]"
        lines.append(f" * @param {{{{{fields}}}}} {shown}")
        args.append("query")
    lines.append(f" * @returns {{Promise<{answer}>}}")
    lines.append(" */")
    target = f"`{url}`" + (" + search(query)" if in_query else "")
    sent = ", body" if body is not None else ""
    lines.append(f'export const {name} = ({", ".join(args)}) => api("{method}", {target}{sent});')
    return [*lines, ""]


def render_js() -> str:
    """The text of `web/js/rest.js`."""
    document = openapi()
    names = function_names()
    lines = [
        "// The REST API's types and one function per JSON operation, for the dashboard (JSDoc,",
        "// checked by tsc). Generated by `python -m server.gen_client` from the app's OpenAPI",
        "// document; do not edit.",
        "",
        'import { api } from "./api.js";',
        "",
        "/** A query string (`?a=1&b=x`) of the given values; undefined ones are left out.",
        " * @param {Object<string, string|number|boolean|null|undefined>} [query] */",
        "function search(query = {}) {",
        "  const given = Object.entries(query).filter(([, v]) => v !== undefined);",
        "  return given.length",
        "    ? `?${new URLSearchParams(given.map(([k, v]) => [k, String(v)])).toString()}`",
        '    : "";',
        "}",
        "",
    ]
    for name, schema in sorted(document["components"]["schemas"].items()):
        lines += [*_typedef(name, schema), ""]
    for path, item in document["paths"].items():
        for method, operation in item.items():
            key = (method.upper(), path)
            if key in names:
                lines += _operation(method.upper(), path, operation, names[key])
    text = "\n".join(lines)
    return re.sub(r"\n{3,}", "\n\n", text).rstrip("\n") + "\n"


def main() -> int:
    JS.write_text(render_js(), "utf-8")
    sys.stdout.write(f"wrote {JS.relative_to(ROOT)}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
