"""Request and response models of the jobs API (``JobCreate``, ``JobPublic``, ``JobsPublic``)."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, StrictInt, field_validator

from service.store import JobRecord, JobStatus


class JobCreate(BaseModel):
    """Slicing parameters of a new job: the CLI's options in snake_case; absent means auto.

    Sent as the ``parameters`` form field (JSON text) of ``POST /v1/jobs``.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    method: Literal["compound", "vertical", "virtual-edge"] = "compound"
    contour: Literal["min-angle", "crust"] = Field(
        "min-angle", description="How a layer's points are connected (min-angle: Algorithm 1)."
    )
    layers: StrictInt | None = Field(None, ge=1, description="Number of equal slabs.")
    layer_thickness: float | None = Field(None, gt=0, description="Slab thickness 2δ.")
    build_direction: tuple[float, float, float] = Field(
        (0.0, 0.0, 1.0), description="Build direction (any non-zero vector)."
    )
    column_radius: float | None = Field(None, gt=0, description="R of the R-column (DEF.2).")
    cluster_distance: float | None = Field(None, gt=0, description="r, class threshold (II.B).")
    neighbors: StrictInt | None = Field(None, ge=3, le=1000, description="K of Algorithm 1.")
    stop_distance: float | None = Field(None, gt=0, description="ε, stop distance of Alg. 1.")

    @field_validator(
        "layer_thickness",
        "build_direction",
        "column_radius",
        "cluster_distance",
        "stop_distance",
        mode="before",
    )
    @classmethod
    def _no_booleans(cls, value: object) -> object:
        """JSON ``true`` is not a number (pydantic's lax mode would read it as 1)."""
        items = value if isinstance(value, list | tuple) else (value,)
        if any(isinstance(item, bool) for item in items):
            raise ValueError("a number is expected, not a boolean")
        return value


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
    parameters: JobCreate
    warnings: int | None = Field(
        None,
        description="Number of warnings in the result's `warnings` list (null until it succeeds).",
    )

    @classmethod
    def from_record(cls, record: JobRecord) -> JobPublic:
        """The public view of a stored job."""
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
            parameters=JobCreate.model_validate(record.parameter_values),
            warnings=record.warnings,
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


class Health(BaseModel):
    """Liveness or readiness."""

    status: Literal["ok", "unavailable"]
    checks: dict[str, bool] = Field(default_factory=dict)


def _time(value: float | None) -> datetime | None:
    return None if value is None else datetime.fromtimestamp(value, tz=UTC)
