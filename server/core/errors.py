"""Errors of the server's services that carry the HTTP answer they mean (the app answers them
with that status and `{"detail": message}`, as FastAPI's own errors)."""

from __future__ import annotations

from typing import Any

from server.core.security import ERROR_BODY

SERVICE_RESPONSES: dict[int | str, dict[str, Any]] = {
    404: {"description": "no such recording or run", **ERROR_BODY},
    409: {"description": "not now (nothing open, one running, a replay shown)", **ERROR_BODY},
    507: {"description": "the recordings folder is at its cap", **ERROR_BODY},
}
"""Responses a recording, replay or SLAM-run route may give (`ServiceError`s)."""


class ServiceError(Exception):
    """A request a service cannot carry out; `status` is the HTTP answer (404, 409, 422, ...)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
