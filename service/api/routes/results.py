"""``/v1/jobs/{id}/result…``: the JSON (gzip, ETag), every export of the table, layer SVGs."""

from __future__ import annotations

import datetime as dt
import enum
import inspect
import os
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import IO, Annotated, Any

import anyio
from fastapi import APIRouter, Header, Query, Request, Response
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, JSONResponse
from starlette.types import Receive, Scope, Send

from service.api.deps import OwnerDep, StorageDep, StoreDep
from service.api.problems import ProblemError, problem_responses
from service.api.result_models import ResultDocument
from service.api.routes.lookup import get_own_job
from service.results import RESULT_JSON, RESULT_JSON_GZ, export_bytes, load_result
from service.storage import ObjectStore
from service.storage.keys import join
from service.store import JobRecord, JobStatus, JobStore
from slicer_core.export import EXPORTS, Export, export_for_extension, svg_layer
from slicer_core.export.table import DEFAULT_PIXEL_SIZE

router = APIRouter(prefix="/jobs", tags=["results"])

SVG = "image/svg+xml"
_ERRORS = problem_responses(401, 404, 409, 410)


class OpenFileResponse(FileResponse):
    """A ``FileResponse`` of a file opened (by the result store) before the response starts.

    The length comes from the open file, and every byte is read from it: a DELETE (or a
    hand) that removes the object meanwhile cannot cut the body short, as starlette's own
    response would (it stats and opens the path only once the 200 is on its way).
    """

    def __init__(self, handle: IO[bytes], key: str, **kwargs: Any) -> None:
        self._handle = handle
        super().__init__(key, stat_result=os.fstat(handle.fileno()), **kwargs)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        extensions = {k: v for k, v in scope.get("extensions", {}).items() if "pathsend" not in k}
        try:
            await super().__call__({**scope, "extensions": extensions}, receive, send)
        finally:
            self._handle.close()

    @asynccontextmanager
    async def _open_file(self) -> AsyncIterator[anyio.AsyncFile[bytes]]:
        yield anyio.wrap_file(self._handle)


def finished_job(store: JobStore, owner: str, job_id: str) -> tuple[JobRecord, str]:
    """The job and the folder (key prefix) of its result files; 409 unless it succeeded,
    410 once it expired."""
    record = get_own_job(store, owner, job_id)
    if record.status == JobStatus.EXPIRED:
        raise _expired(job_id)
    if record.status != JobStatus.SUCCEEDED or record.result_path is None:
        raise ProblemError(
            409,
            f"job {job_id} is {record.status.value}; results exist once it has succeeded",
            title="Result not available",
        )
    return record, record.result_path


def _expired(job_id: str) -> ProblemError:
    return ProblemError(
        410,
        f"the files of job {job_id} expired (result_ttl_s) and were removed",
        title="Result expired",
    )


def gone_problem(store: JobStore, owner: str, job_id: str) -> ProblemError:
    """The result files are missing: 404 when the job was deleted meanwhile, else 410."""
    record = get_own_job(store, owner, job_id)  # raises the 404 of a job deleted meanwhile
    if record.status == JobStatus.EXPIRED:  # expired meanwhile
        return _expired(job_id)
    return ProblemError(
        410, f"the result files of job {job_id} are no longer available", title="Result gone"
    )


def not_modified(if_none_match: str | None, etag: str) -> bool:
    if if_none_match is None:
        return False
    candidates = {tag.strip().removeprefix("W/") for tag in if_none_match.split(",")}
    return "*" in candidates or etag in candidates


def _file(
    served: tuple[JobStore, str, str],
    storage: ObjectStore,
    key: str,
    media_type: str,
    etag: str,
    if_none_match: str | None,
    **headers: str,
) -> Response:
    headers = {"ETag": etag, "Cache-Control": "private, max-age=31536000, immutable", **headers}
    if not_modified(if_none_match, etag):
        return Response(status_code=304, headers=headers)
    try:
        handle = storage.open(key)  # whole before the 200 starts; closed by the response
    except FileNotFoundError:
        raise gone_problem(*served) from None
    return OpenFileResponse(handle, key, media_type=media_type, headers=headers)


NOT_MODIFIED = {304: {"description": "Not modified (If-None-Match matched the ETag)."}}
_BINARY = {"type": "string", "format": "binary"}
_DOCUMENT = {"$ref": f"#/components/schemas/{ResultDocument.__name__}"}  # via getJobResult


def _binary(
    media_type: str, description: str, *, etag: bool = True
) -> dict[int | str, dict[str, Any]]:
    """The responses of a route whose 200 is a file of this media type (bytes, not JSON)."""
    return {
        200: {"content": {media_type: {"schema": _BINARY}}, "description": description},
        **(NOT_MODIFIED if etag else {}),
        **_ERRORS,
    }


IfNoneMatch = Annotated[str | None, Header(description="An ETag from an earlier response.")]


def _json(
    record: JobRecord,
    storage: ObjectStore,
    folder: str,
    served: tuple[JobStore, str, str],
    request: Request,
    if_none_match: str | None,
) -> Response:
    """The JSON file, gzip-encoded when the client accepts it; ETag and 304."""
    accepted = request.headers.get("accept-encoding", "")
    gzip = any(
        part.split(";")[0].strip() == "gzip" and "q=0" not in part.replace(" ", "")
        for part in accepted.split(",")
    )
    if gzip:
        return _file(
            served,
            storage,
            join(folder, RESULT_JSON_GZ),
            "application/json",
            f'"{record.result_etag}-gzip"',
            if_none_match,
            **{"Content-Encoding": "gzip", "Vary": "Accept-Encoding"},
        )
    return _file(
        served,
        storage,
        join(folder, RESULT_JSON),
        "application/json",
        f'"{record.result_etag}"',
        if_none_match,
        Vary="Accept-Encoding",
    )


@router.get(
    "/{job_id}/result",
    operation_id="getJobResult",
    summary="The result document (slicer-result/1 JSON)",
    response_class=JSONResponse,
    response_model=ResultDocument,
    responses={
        200: {"description": "The result document (gzip-encoded when the client accepts it)."},
        **NOT_MODIFIED,
        **_ERRORS,
    },
)
def get_job_result(
    job_id: str,
    request: Request,
    store: StoreDep,
    storage: StorageDep,
    owner: OwnerDep,
    if_none_match: IfNoneMatch = None,
) -> Response:
    """The JSON of DESIGN §4; gzip-encoded when the client accepts it; ETag and 304."""
    record, folder = finished_job(store, owner, job_id)
    return _json(record, storage, folder, (store, owner, job_id), request, if_none_match)


ResultFormat = enum.StrEnum(  # type: ignore[misc]
    "ResultFormat", {entry.extension: entry.extension for entry in EXPORTS}
)
"""The suffixes of ``result.{format}``: one per entry of the export table."""

_FORMATS = ", ".join(f"`{e.extension}` ({e.title[0].lower()}{e.title[1:]})" for e in EXPORTS)


def _exports_content() -> dict[int | str, dict[str, Any]]:
    content: dict[str, dict[str, Any]] = {}
    for entry in EXPORTS:
        media_type = entry.media_type.split(";")[0]
        schema = _DOCUMENT if entry.name == "json" else _BINARY
        content.setdefault(media_type, {"schema": schema})
    return {
        200: {"content": content, "description": "The result in the format asked for."},
        **NOT_MODIFIED,
        **problem_responses(401, 404, 409, 410, 422),
    }


PixelSize = Annotated[
    float, Query(gt=0, le=100, description="Pixel side of the PNG masks (`zip`) in mm.")
]


def _export_handler(entry: Export) -> Callable[..., Response]:
    """The handler of ``/result.EXTENSION`` for one entry of the export table:
    `get_job_result_format` with that format fixed. Its signature keeps only the options
    the entry takes (``pixel_size`` for the PNG masks), so each route declares its own."""
    fixed = ResultFormat(entry.extension)

    def handler(
        job_id: str,
        request: Request,
        store: StoreDep,
        storage: StorageDep,
        owner: OwnerDep,
        if_none_match: IfNoneMatch = None,
        pixel_size: PixelSize = DEFAULT_PIXEL_SIZE,
    ) -> Response:
        return get_job_result_format(
            job_id, fixed, request, store, storage, owner, if_none_match, pixel_size
        )

    signature = inspect.signature(handler)
    taken = _EXPORT_OPTIONS.get(entry.name, ())
    kept = [p for p in signature.parameters.values() if p.name in taken or p.name not in _OPTIONS]
    handler.__signature__ = signature.replace(parameters=kept)  # type: ignore[attr-defined]
    handler.__name__ = f"get_job_result_{entry.name.replace('-', '_')}"
    handler.__doc__ = f"The same as ``result.{{format}}`` with format ``{entry.extension}``."
    return handler


_OPTIONS = ("pixel_size",)
"""The query options of `get_job_result_format` that only some exports take."""
_EXPORT_OPTIONS = {"png-zip": ("pixel_size",)}
"""Per export name, the options of `_OPTIONS` that its route declares."""


def _operation_id(entry: Export) -> str:
    """``getJobResult`` + the extension in camel case: getJobResultSvg, getJobResultSheetSvg."""
    parts = entry.extension.replace("-", ".").split(".")
    return "getJobResult" + "".join(part[:1].upper() + part[1:] for part in parts)


@router.get(
    "/{job_id}/result.{format}",
    operation_id="getJobResultFormat",
    summary="The result in one format of the export table",
    response_class=Response,
    responses=_exports_content(),
)
def get_job_result_format(
    job_id: str,
    format: Annotated[ResultFormat, PathParam(description=f"One of: {_FORMATS}.")],
    request: Request,
    store: StoreDep,
    storage: StorageDep,
    owner: OwnerDep,
    if_none_match: IfNoneMatch = None,
    pixel_size: PixelSize = DEFAULT_PIXEL_SIZE,
) -> Response:
    """One export: ``json`` is the document of ``/result``; the others are made from it on
    first request (then cached), with an ETag of the document, the format and its options.
    Printable formats (svg, cli, 3mf, zip) hold only closed sections."""
    record, folder = finished_job(store, owner, job_id)
    served = (store, owner, job_id)
    entry = export_for_extension(str(format.value))
    if entry.name == "json":
        return _json(record, storage, folder, served, request, if_none_match)
    options = f"-{pixel_size!r}" if entry.name == "png-zip" else ""
    etag = f'"{record.result_etag}-{entry.name}{options}"'
    headers = {"ETag": etag, "Cache-Control": "private, max-age=31536000, immutable"}
    if entry.extension != "svg" and not entry.extension.endswith(".svg"):
        headers["Content-Disposition"] = f'attachment; filename="{record.id}.{entry.extension}"'
    if not_modified(if_none_match, etag):
        return Response(status_code=304, headers=headers)
    document = join(folder, RESULT_JSON)
    finished = record.finished_at if record.finished_at is not None else 0.0
    day = dt.datetime.fromtimestamp(finished, dt.UTC).date()
    try:
        if not storage.exists(document):  # (a cached export of a deleted job is gone too)
            raise FileNotFoundError(document)
        data = export_bytes(storage, document, entry.name, day=day, pixel_size=pixel_size)
    except FileNotFoundError:
        raise gone_problem(*served) from None
    return Response(data, media_type=entry.media_type, headers=headers)


@router.get(
    "/{job_id}/layers/{index}.svg",
    operation_id="getJobLayerSvg",
    summary="One layer as SVG",
    response_class=Response,
    responses=_binary(SVG, "The layer's contours as SVG.", etag=False),
)
async def get_job_layer_svg(
    job_id: str,
    index: Annotated[int, PathParam(ge=0, le=1_000_000, description="Layer index from 0.")],
    store: StoreDep,
    storage: StorageDep,
    owner: OwnerDep,
) -> Response:
    """A drawing of one layer's contours (404 when the index is beyond the last layer)."""
    _, folder = await anyio.to_thread.run_sync(finished_job, store, owner, job_id)
    try:
        result = await anyio.to_thread.run_sync(load_result, storage, join(folder, RESULT_JSON))
    except FileNotFoundError:
        raise await anyio.to_thread.run_sync(gone_problem, store, owner, job_id) from None
    if index >= len(result.layers):
        raise ProblemError(
            404,
            f"layer {index} does not exist; the result has {len(result.layers)} layers",
            title="Layer not found",
        )
    text = await anyio.to_thread.run_sync(svg_layer, result, index)
    return Response(text, media_type=SVG)


# One route per file export too (/result.svg and /result.cli are DESIGN §4's URLs): each
# declares one media type, so a generated client reads its bytes (it types result.{format}
# by its first media type, JSON); ids getJobResultSvg, getJobResultCli, getJobResult3mf, ...
for _entry in EXPORTS:  # each inserted before result.{format} in the route list
    if _entry.name == "json":
        continue  # the document is /result (and result.json)
    router.add_api_route(
        f"/{{job_id}}/result.{_entry.extension}",
        _export_handler(_entry),
        methods=["GET"],
        operation_id=_operation_id(_entry),
        summary=f"{_entry.title} (the same as result.{{format}} with format {_entry.extension})",
        response_class=Response,
        responses=_binary(_entry.media_type.split(";")[0], f"{_entry.title}."),
    )
    router.routes.insert(0, router.routes.pop())
