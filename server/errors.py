"""Errors of the server's services that carry the HTTP answer they mean (the app answers them
with that status and `{"detail": message}`, as FastAPI's own errors)."""

from __future__ import annotations


class ServiceError(Exception):
    """A request a service cannot carry out; `status` is the HTTP answer (404, 409, 422, ...)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
