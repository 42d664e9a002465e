"""``GET /v1/jobs/{id}/events``: Server-Sent Events with progress, then the final status."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Any

import anyio
from fastapi import APIRouter
from sse_starlette import EventSourceResponse, ServerSentEvent

from service.api.deps import OwnerDep, StoreDep
from service.api.problems import problem_responses
from service.api.routes.lookup import get_own_job
from service.api.schemas import JobPublic
from service.store import JobStore

router = APIRouter(prefix="/jobs", tags=["jobs"])
POLL_S = 0.2


async def job_events(store: JobStore, job_id: str) -> AsyncIterator[ServerSentEvent]:
    """``progress`` whenever status or progress changes, then one ``status`` event; done."""
    last: tuple[Any, ...] | None = None
    while True:
        record = await anyio.to_thread.run_sync(store.get, job_id)
        if record is None:
            return
        job = JobPublic.from_record(record)
        state = (job.status, job.progress.layers_done, job.progress.layers_total)
        if state != last:
            last = state
            payload = {"status": job.status.value, **job.progress.model_dump()}
            yield ServerSentEvent(data=json.dumps(payload), event="progress")
        if job.status.finished:
            yield ServerSentEvent(data=job.model_dump_json(), event="status")
            return
        await asyncio.sleep(POLL_S)


@router.get(
    "/{job_id}/events",
    operation_id="streamJobEvents",
    summary="Follow a job's progress as Server-Sent Events",
    response_class=EventSourceResponse,
    responses={
        200: {
            "description": "``progress`` events, then a final ``status`` event (a JobPublic).",
            "content": {"text/event-stream": {"schema": {"type": "string"}}},
        },
        **problem_responses(401, 404),
    },
)
async def stream_job_events(job_id: str, store: StoreDep, owner: OwnerDep) -> EventSourceResponse:
    """Stream until the job is finished (the last event carries the whole job)."""
    record = await anyio.to_thread.run_sync(get_own_job, store, owner, job_id)
    return EventSourceResponse(job_events(store, record.id), ping=15)
