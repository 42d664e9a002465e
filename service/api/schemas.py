"""Response models of the jobs API (``JobPublic``, ``JobsPublic``); the request's parameters
are ``service.api.parameters.SliceParametersIn``."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Literal

from pydantic import BaseModel, Field

from service.api.parameters import SliceParametersIn
from service.api.result_models import Count, Point2
from service.store import DeliveryRecord, DeliveryStatus, JobRecord, JobStatus


class Progress(BaseModel):
    """Layers sliced so far (``layers_total`` is null until the plan is known)."""

    layers_done: int
    layers_total: int | None


class JobError(BaseModel):
    """Why the job failed (or why its last attempt was retried)."""

    type: str
    title: str
    detail: str | None


class JobInput(BaseModel):
    """The uploaded cloud, as the reader saw it at submission."""

    name: str
    format: str
    points: int
    dropped: int
    bytes: int
    sha256: str


class WebhookDelivery(BaseModel):
    """One event of the job and how its delivery to the ``callback_url`` goes."""

    id: str = Field(description="The event's `webhook-id` header (the same on every attempt).")
    type: str = Field(description="The event type: `job.` and the terminal status.")
    status: DeliveryStatus = Field(description="pending (will be tried), delivered or failed.")
    attempts: int = Field(description="Attempts made so far.")
    created_at: datetime = Field(description="When the event happened.")
    last_attempt_at: datetime | None
    last_status_code: int | None = Field(description="HTTP status of the last answer.")
    last_error: str | None = Field(description="Why the last attempt failed.")
    next_attempt_at: datetime | None = Field(description="When it is tried next (pending only).")
    delivered_at: datetime | None

    @classmethod
    def from_record(cls, record: DeliveryRecord) -> WebhookDelivery:
        """The public view of a stored delivery."""
        return cls(
            id=record.id,
            type=record.event_type,
            status=record.status,
            attempts=record.attempts,
            created_at=datetime.fromtimestamp(record.created_at, tz=UTC),
            last_attempt_at=_time(record.last_attempt_at),
            last_status_code=record.last_status_code,
            last_error=record.last_error,
            next_attempt_at=_time(record.next_attempt_at),
            delivered_at=_time(record.delivered_at),
        )


class JobWebhook(BaseModel):
    """Where the job's terminal events go, and their deliveries (oldest first)."""

    url: str
    deliveries: list[WebhookDelivery]


class JobPublic(BaseModel):
    """A job as clients see it."""

    id: str
    status: JobStatus
    attempts: int = Field(description="Attempts started so far.")
    cancel_requested: bool
    progress: Progress
    error: JobError | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    input: JobInput
    parameters: SliceParametersIn
    warnings: int | None = Field(
        None,
        description="Number of warnings in the result's `warnings` list (null until it succeeds).",
    )
    webhook: JobWebhook | None = Field(
        None, description="The callback_url and its event deliveries (null without one)."
    )

    @classmethod
    def from_record(cls, record: JobRecord, deliveries: Sequence[DeliveryRecord] = ()) -> JobPublic:
        """The public view of a stored job (with its webhook deliveries, if given)."""
        webhook = None
        if record.callback_url is not None:
            webhook = JobWebhook(
                url=record.callback_url,
                deliveries=[WebhookDelivery.from_record(d) for d in deliveries],
            )
        error = None
        if record.error_type is not None:
            error = JobError(
                type=record.error_type,
                title=record.error_title or "",
                detail=record.error_detail,
            )
        return cls(
            id=record.id,
            status=record.status,
            attempts=record.attempt,
            cancel_requested=record.cancel_requested_at is not None,
            progress=Progress(layers_done=record.layers_done, layers_total=record.layers_total),
            error=error,
            created_at=datetime.fromtimestamp(record.created_at, tz=UTC),
            started_at=_time(record.started_at),
            finished_at=_time(record.finished_at),
            input=JobInput(
                name=record.input_name,
                format=record.input_format,
                points=record.input_points,
                dropped=record.input_dropped,
                bytes=record.input_bytes,
                sha256=record.input_sha256,
            ),
            parameters=SliceParametersIn.model_validate(record.parameter_values),
            warnings=record.warnings,
            webhook=webhook,
        )


class JobsPublic(BaseModel):
    """A page of jobs, newest first, and the total number of the caller's jobs."""

    data: list[JobPublic]
    count: int


class StreamTokenPublic(BaseModel):
    """A short-lived token that lets its bearer follow one job's events."""

    token: str = Field(description="Pass as ``?token=`` to the job's events.")
    expires_at: datetime = Field(description="When the token stops working.")
    expires_in: int = Field(description="Seconds from now until then.")
    events_url: str = Field(description="The job's events URL with the token.")


class LayerPointsPublic(BaseModel):
    """One layer's input points, in the result's frame, to draw under its contours."""

    index: int = Field(description="The layer's index.")
    z: float = Field(description="The layer's height (``layers[index].z``).")
    total: Count = Field(description="The layer's points (``layers[index].points``).")
    count: Count = Field(description="How many are in ``points``: ``min(total, limit)``.")
    sampled: bool = Field(
        description="True when ``count < total``: ``points`` is an even sample of the "
        "layer's points (every ``total / count``-th in height order)."
    )
    points: list[Point2] = Field(
        description="x, y of each point in the frame of the contours (millimetres on the "
        "bed once placed): the points of the slab ``|z - h| <= t/2`` the layer was scored on."
    )


class Health(BaseModel):
    """Liveness or readiness."""

    status: Literal["ok", "unavailable"]
    checks: dict[str, bool] = Field(default_factory=dict)


def _time(value: float | None) -> datetime | None:
    return None if value is None else datetime.fromtimestamp(value, tz=UTC)
