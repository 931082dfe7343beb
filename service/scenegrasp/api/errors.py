"""What went wrong in a plan request, once for both front doors: each exception is one outcome,
with its metrics label, HTTP status and gRPC status code.

    RequestError (the caller's input)      invalid      422 (413 when too large)  INVALID_ARGUMENT
    PlanInputError (a frame that cannot    invalid      422                       INVALID_ARGUMENT
      be placed in its cell, core/cell.py)
    NotReady (models still loading)        unavailable  503                       UNAVAILABLE
    FileNotFoundError (a network missing)  unavailable  503                       UNAVAILABLE
    Overloaded (the queue is full)         overloaded   429 + Retry-After         RESOURCE_EXHAUSTED
    TimeoutError (past the deadline)       timeout      504                       DEADLINE_EXCEEDED
    CallerGone, CancelledError (the        cancelled    499 (nobody reads it)     CANCELLED
      caller went away; its plan is not started)
    anything else (a failure of ours)      error        500                       INTERNAL (logged)
"""

from __future__ import annotations

import hmac
from concurrent.futures import CancelledError
from dataclasses import dataclass

from scenegrasp.api.schemas import RequestError, TooLarge
from scenegrasp.core.cell import PlanInputError


class NotReady(Exception):
    """The service cannot plan yet: its models are loading, or failed to load."""


class Overloaded(Exception):
    """The plan queue is full; ``retry_after_s``: when a place is likely to be free."""

    def __init__(self, message: str, retry_after_s: int):
        super().__init__(message)
        self.retry_after_s = retry_after_s


class CallerGone(Exception):
    """The caller went away (a closed connection) before its answer was ready."""


@dataclass(frozen=True)
class Outcome:
    label: str  # the metrics' status label
    http_status: int
    grpc_code: str  # a grpc.StatusCode name
    field: str  # the request field at fault, "" when none
    message: str
    logged: bool = False  # a failure of ours, logged with its traceback
    retry_after_s: int | None = None  # for overload: the HTTP Retry-After header


def token_matches(expected: str | None, presented: str | None) -> bool:
    """Whether ``presented`` (an Authorization value) carries the server's bearer token; any value
    passes when the server has none (`serve --token-file` unset). Compared in constant time."""
    if expected is None:
        return True
    return presented is not None and hmac.compare_digest(presented.encode(), f"Bearer {expected}".encode())


def outcome_of(exc: BaseException, request_id: str) -> Outcome:
    if isinstance(exc, RequestError):
        return Outcome("invalid", 413 if isinstance(exc, TooLarge) else 422, "INVALID_ARGUMENT", exc.field, exc.message)
    if isinstance(exc, PlanInputError):
        return Outcome("invalid", 422, "INVALID_ARGUMENT", f"request.{exc.field}", exc.message)
    if isinstance(exc, NotReady):
        return Outcome("unavailable", 503, "UNAVAILABLE", "", str(exc))
    if isinstance(exc, FileNotFoundError):
        return Outcome("unavailable", 503, "UNAVAILABLE", "request.method", str(exc))
    if isinstance(exc, Overloaded):
        return Outcome("overloaded", 429, "RESOURCE_EXHAUSTED", "", str(exc), retry_after_s=exc.retry_after_s)
    if isinstance(exc, (CallerGone, CancelledError)):
        return Outcome("cancelled", 499, "CANCELLED", "", "the caller went away; its plan was not started or its answer dropped")
    if isinstance(exc, TimeoutError):
        return Outcome("timeout", 504, "DEADLINE_EXCEEDED", "request.options.timeout_s", "the plan took longer than the request's deadline")
    return Outcome("error", 500, "INTERNAL", "", f"internal error ({type(exc).__name__}); request id {request_id}", logged=True)
