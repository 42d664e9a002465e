"""RFC 9457 problem+json: the one place where every error becomes an HTTP response."""

from __future__ import annotations

import errno
import logging
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from service.api.context import request_id
from slicer_core.errors import SlicerError

PROBLEM_MEDIA_TYPE = "application/problem+json"
log = logging.getLogger("slicer.api")


class ProblemDetail(BaseModel):
    """One reason of a 422: where (``loc``) and what (``msg``)."""

    loc: list[str | int]
    msg: str
    type: str


class Problem(BaseModel):
    """An RFC 9457 problem document."""

    type: str = Field("about:blank", description="A URI naming the kind of problem.")
    title: str = Field(description="Short, stable summary of the kind of problem.")
    status: int = Field(description="The HTTP status code.")
    detail: str | None = Field(None, description="What went wrong this time.")
    instance: str | None = Field(None, description="The request path.")
    request_id: str | None = Field(None, description="The X-Request-ID of the request.")
    errors: list[ProblemDetail] | None = Field(None, description="Validation errors, by field.")


class ProblemError(Exception):
    """Raise anywhere in the service to answer with a problem document."""

    def __init__(
        self,
        status: int,
        detail: str | None = None,
        *,
        title: str | None = None,
        headers: dict[str, str] | None = None,
        errors: list[dict[str, Any]] | None = None,
    ) -> None:
        super().__init__(detail or title or HTTPStatus(status).phrase)
        self.status = status
        self.title = title or HTTPStatus(status).phrase
        self.detail = detail
        self.headers = headers
        self.errors = errors


def field_error(loc: list[str | int], msg: str, kind: str = "value_error") -> ProblemError:
    """A 422 that names the offending field."""
    return ProblemError(
        422,
        f"{'.'.join(map(str, loc))}: {msg}",
        title="Invalid request",
        errors=[{"loc": loc, "msg": msg, "type": kind}],
    )


def problem_response(
    request: Request,
    status: int,
    *,
    title: str | None = None,
    detail: str | None = None,
    headers: dict[str, str] | None = None,
    errors: list[dict[str, Any]] | None = None,
) -> JSONResponse:
    """Build the problem+json response."""
    body: dict[str, Any] = {
        "type": "about:blank",
        "title": title or HTTPStatus(status).phrase,
        "status": status,
        "detail": detail,
        "instance": request.url.path,
        "request_id": request_id.get(),
    }
    if errors is not None:
        body["errors"] = errors
    return JSONResponse(
        jsonable_encoder(body), status_code=status, headers=headers, media_type=PROBLEM_MEDIA_TYPE
    )


def disk_full(error: BaseException) -> bool:
    """Whether ``error`` (or what caused it) is a full disk or quota, on a file or the store."""
    seen: BaseException | None = error
    for _ in range(8):
        if seen is None:
            return False
        if isinstance(seen, OSError) and seen.errno in (errno.ENOSPC, errno.EDQUOT):
            return True
        if "database or disk is full" in str(seen) or "No space left on device" in str(seen):
            return True
        seen = getattr(seen, "orig", None) or seen.__cause__ or seen.__context__
    return False


def unexpected_problem(path: str, error: BaseException) -> JSONResponse:
    """The answer to an error nothing else handled: 507 on a full disk, else 500.

    Built without a ``Request`` so that the request-id middleware can answer with it
    (it still knows the request id; the app's outermost handler no longer does).
    """
    if disk_full(error):
        log.error("disk full", exc_info=error)
        status, title = 507, "Insufficient storage"
        detail = "the server's disk is full; retry later"
    else:
        log.error("unhandled error", exc_info=error)
        status, title, detail = 500, HTTPStatus(500).phrase, "an unexpected error occurred"
    body = {
        "type": "about:blank",
        "title": title,
        "status": status,
        "detail": detail,
        "instance": path,
        "request_id": request_id.get(),
    }
    headers = {"Retry-After": "30"} if status == 507 else None
    return JSONResponse(body, status_code=status, headers=headers, media_type=PROBLEM_MEDIA_TYPE)


def _clean_errors(raw: list[Any]) -> list[dict[str, Any]]:
    return [
        {
            "loc": list(item.get("loc", ())),
            "msg": str(item.get("msg", "")),
            "type": str(item.get("type", "")),
        }
        for item in raw
    ]


def install_problem_handlers(app: FastAPI) -> None:
    """Register the handlers that turn every error into problem+json."""

    @app.exception_handler(ProblemError)
    async def _problem(request: Request, error: ProblemError) -> JSONResponse:
        return problem_response(
            request,
            error.status,
            title=error.title,
            detail=error.detail,
            headers=error.headers,
            errors=error.errors,
        )

    @app.exception_handler(SlicerError)
    async def _slicer(request: Request, error: SlicerError) -> JSONResponse:
        return problem_response(request, 422, title=error.title, detail=str(error))

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, error: RequestValidationError) -> JSONResponse:
        errors = _clean_errors(list(error.errors()))
        detail = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in errors)
        return problem_response(request, 422, title="Invalid request", detail=detail, errors=errors)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, error: StarletteHTTPException) -> JSONResponse:
        detail = error.detail if error.detail != HTTPStatus(error.status_code).phrase else None
        return problem_response(
            request, error.status_code, detail=detail, headers=getattr(error, "headers", None)
        )

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, error: Exception) -> JSONResponse:
        # RequestContextMiddleware answers first (with the request id); this is a fallback
        return unexpected_problem(request.url.path, error)


def use_problem_media_type(schema: dict[str, Any]) -> dict[str, Any]:
    """Make every 4xx/5xx of an OpenAPI document a problem+json ``Problem``."""
    problem = {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}}
    for path in schema.get("paths", {}).values():
        for operation in path.values():
            for status, response in operation.get("responses", {}).items():
                if status[0] in "45":
                    response["content"] = problem
    components = schema.get("components", {}).get("schemas", {})
    for unused in ("HTTPValidationError", "ValidationError"):
        components.pop(unused, None)
    return schema


def problem_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` entries for these error statuses."""
    return {
        status: {
            "model": Problem,
            "description": HTTPStatus(status).phrase,
        }
        for status in statuses
    }
