"""``/v1/jobs/{id}/layers/{index}/points``: a layer's input points, to draw under its sections.

The result document has only each layer's point count; this route reads the job's stored
input again (as the worker read it) and gives the layer's slab of it, placed as the slice
placed it (units, scale, build direction, bed), so the points overlay the contours exactly.
The first request of a job reads and places its whole input (a million points: about 3 s
at load 14, beside 9 s for the slice plan itself); the placed cloud of the last two jobs
is cached, so moving through the layers costs only the slab's JSON.
A mesh is cut exactly, not sliced as points: its jobs get 409 (submit with ``as_points``
to slice a mesh's vertices as a cloud, whose layers have points).
"""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, Query, Response
from fastapi import Path as PathParam

from service.api.deps import OwnerDep, StorageDep, StoreDep
from service.api.problems import ProblemError, problem_responses
from service.api.routes.results import (
    NOT_MODIFIED,
    IfNoneMatch,
    finished_job,
    gone_problem,
    not_modified,
)
from service.api.schemas import LayerPointsPublic
from service.results import RESULT_JSON, load_layer_points, load_result
from service.storage.keys import join
from service.store import JobRecord

router = APIRouter(prefix="/jobs", tags=["results"])

DEFAULT_LIMIT = 20_000  # about 0.8 MB of JSON (full-precision doubles), made in ~0.1 s
MAX_LIMIT = 200_000

Limit = Annotated[
    int,
    Query(
        ge=1,
        le=MAX_LIMIT,
        description="At most this many points; a layer with more gets an even sample "
        "(``sampled: true``).",
    ),
]


@router.get(
    "/{job_id}/layers/{index}/points",
    operation_id="getJobLayerPoints",
    summary="One layer's input points (the slab it was scored on), in the contours' frame",
    response_model=LayerPointsPublic,
    responses={
        200: {"description": "The layer's points (evenly sampled above ``limit``)."},
        **NOT_MODIFIED,
        **problem_responses(401, 404, 409, 410, 422),
    },
)
def get_job_layer_points(
    job_id: str,
    index: Annotated[int, PathParam(ge=0, le=1_000_000, description="Layer index from 0.")],
    store: StoreDep,
    storage: StorageDep,
    owner: OwnerDep,
    limit: Limit = DEFAULT_LIMIT,
    if_none_match: IfNoneMatch = None,
) -> Response:
    """The points of layer ``index``: 404 beyond the last layer, 409 for a mesh job (cut
    exactly: no points), 410 once the job's files expired; ETag and 304."""
    record, folder = finished_job(store, owner, job_id)
    key = join(folder, RESULT_JSON)
    try:
        for stored in (key, record.input_path):  # (what is cached of a removed job is gone too)
            if not storage.exists(stored):
                raise FileNotFoundError(stored)
        result = load_result(storage, key)
        if index >= len(result.layers):
            raise ProblemError(
                404,
                f"layer {index} does not exist; the result has {len(result.layers)} layers",
                title="Layer not found",
            )
        found = load_layer_points(
            storage, record.input_path, record.input_format, _as_points(record), key
        )
    except FileNotFoundError:
        raise gone_problem(store, owner, job_id) from None
    if found is None:
        raise ProblemError(
            409,
            f"job {job_id} cut a mesh exactly: its layers have no points (submit the file "
            "with as_points to slice its vertices as a point cloud)",
            title="No layer points",
        )
    etag = f'"{record.result_etag}-points-{index}-{limit}"'
    headers = {"ETag": etag, "Cache-Control": "private, max-age=31536000, immutable"}
    if not_modified(if_none_match, etag):
        return Response(status_code=304, headers=headers)
    points = found.layer(index, limit=limit)
    total = found.count(index)
    body = {
        "index": index,
        "z": result.layers[index].z,
        "total": total,
        "count": len(points),
        "sampled": len(points) < total,
        "points": points.tolist(),
    }  # floats as their shortest round-trip text: the same doubles as the input's
    text = json.dumps(body, separators=(",", ":"), allow_nan=False)
    return Response(text, media_type="application/json", headers=headers)


def _as_points(record: JobRecord) -> bool:
    return bool(record.parameter_values.get("as_points", False))
