"""web/js/rest.js is what the OpenAPI document makes (`make generate`), and types what it says."""

from __future__ import annotations

from server import gen_client


def test_the_rest_client_is_up_to_date() -> None:
    assert gen_client.JS.read_text("utf-8") == gen_client.render_js(), (
        "web/js/rest.js is stale: run `make generate` (python -m server.gen_client)"
    )


def test_every_json_operation_has_a_typed_function() -> None:
    js = gen_client.render_js()
    names = gen_client.function_names()
    assert names[("POST", "/api/goal")] == "postGoal"
    assert names[("GET", "/api/workbench/runs")] == "workbenchListRuns"  # two routers' list_runs
    assert names[("GET", "/api/slam-runs")] == "slamRunsListRuns"
    assert "@param {GoalMessage} body" in js and "@returns {Promise<GoalPublic>}" in js
    # the websocket's client messages are typed once, by the protocol
    assert '/** @typedef {import("./protocol.js").GoalMessage} GoalMessage */' in js
    assert "export const getNodeLog = (name, query) =>" in js  # path and query parameters
    assert "@param {{after?: number, lines?: number}} [query]" in js
    assert "export const getMapPng" not in js  # an image: the dashboard links to its URL


def test_json_schemas_become_typescript() -> None:
    ts = gen_client.js_type
    assert ts({"anyOf": [{"type": "number"}, {"type": "null"}]}) == "number|null"
    assert ts({"type": "array", "items": {"$ref": "#/components/schemas/Job"}}) == "Array<Job>"
    assert ts({"type": "object", "additionalProperties": {"type": "integer"}}) == (
        "Object<string, number>"
    )
    assert ts({"enum": ["a", "b"]}) == '"a"|"b"' and ts({"const": 3}) == "3"
    shape = {"type": "object", "properties": {"x": {"type": "number"}}, "required": []}
    assert ts(shape) == "{x?: number}"
    pair = {"type": "array", "prefixItems": [{"type": "string"}, {"type": "boolean"}]}
    assert ts(pair) == "[string, boolean]" and ts({}) == "any"
