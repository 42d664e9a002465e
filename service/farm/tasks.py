"""What a Celery worker does with a message: claim the job in the store, then run it.

``run_job`` runs a whole job exactly as the embedded pool does: the same supervisor code
starts the same job process (``service.workers.entry.run_job``) and holds its lease,
enforces cancel and timeout, and retries or fails the job when the process dies. A
point cloud job with more than ``split_layers`` layers is planned once (its rows
bucketed by height into a band store, ``service.farm.split``) and sent out as layer
ranges (``slice_part``: each reads only its own bands); the part that finishes the
last layer merges them.
"""

from __future__ import annotations

import logging
import os
import threading
import time
import traceback
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from service.farm.claims import add_progress, claim_job, part_started, renew_lease, set_total
from service.files import Layout
from service.settings import Settings
from service.storage import ObjectStore, StorageConfig
from service.storage.keys import attempt_prefix, split_prefix
from service.store import JobRecord, JobStatus, JobStore
from service.workers.hooks import FaultHooks
from service.workers.lifecycle import log_finished, log_started
from service.workers.supervisor import Supervisor

if TYPE_CHECKING:
    from service.farm.app import SlicerCelery

log = logging.getLogger("slicer.farm")

_stores: dict[tuple[int, str], JobStore] = {}
_storages: dict[tuple[int, StorageConfig], ObjectStore] = {}


def store_for(settings: Settings) -> JobStore:
    """One store per process (a forked worker process never reuses its parent's)."""
    key = (os.getpid(), settings.resolved_database_url)
    if key not in _stores:
        _stores[key] = JobStore(settings.resolved_database_url)
    return _stores[key]


def storage_for(settings: Settings) -> ObjectStore:
    """One result store (and S3 client) per process, like ``store_for``."""
    key = (os.getpid(), StorageConfig.from_settings(settings))
    if key not in _storages:
        _storages[key] = key[1].open()
    return _storages[key]


class AttemptSupervisor(Supervisor):
    """The embedded pool's supervisor, narrowed to the one attempt a worker claimed.

    It never claims other jobs (Celery hands them out) and leaves expired leases of
    others to the reconciler.
    """

    def _fill(self) -> None:
        return

    def _recover_expired(self) -> None:
        return

    def run(self, record: JobRecord) -> None:
        """Start the job process for ``record`` and supervise it until it has ended."""
        self._hold(record.id)
        stop = threading.Event()
        renewer = self._start_renewer(stop)  # renews while the job process starts, too
        try:
            self._launch(record)
            while self.active:
                try:
                    self.tick()
                except Exception:  # the store may be briefly unavailable: keep supervising
                    log.exception("supervisor tick failed", extra={"job_id": record.id})
                time.sleep(self.settings.poll_interval_s)
        finally:
            stop.set()
            renewer.join(5)
            self._release(record.id)


def send_job(app: SlicerCelery, job_id: str) -> bool:
    """Queue a message for the job; False (logged) when the broker cannot be reached."""
    from service.farm.app import RUN_JOB

    try:
        app.send_task(RUN_JOB, args=[job_id], retry=False)
        return True
    except Exception:
        log.warning("could not send a job to the broker", extra={"job_id": job_id})
        return False


# ---- whole jobs ---------------------------------------------------------------------


def run_job(app: SlicerCelery, job_id: str) -> str:
    """Task body of ``slicer.run_job``; returns what happened (for logs and tests)."""
    settings = app.slicer_settings
    store = store_for(settings)
    record = store.get(job_id)
    if record is None or record.status.finished:
        return "finished"
    if record.status == JobStatus.RUNNING:
        if store.lease_alive(job_id):  # judged by the store's clock, not this host's
            return "duplicate"  # its attempt is alive somewhere: nothing to do
        # delivered again after its worker was lost: that attempt counts, and the
        # attempt counter ends the loop of a job that kills every worker it meets
        status = store.settle_lost(
            job_id,
            record.attempt,
            "WorkerLost",
            max_attempts=settings.max_attempts,
            detail=f"the worker of attempt {record.attempt} was lost",
        )
        if status != JobStatus.QUEUED:
            return "gave up"
    supervisor = AttemptSupervisor(settings, store)
    claimed = claim_job(store, job_id, supervisor.owner, settings.lease_s)
    if claimed is None:
        return "duplicate"
    if planned_layers(claimed) > settings.split_layers:
        # renewed from now on: opening the store (a first S3 client) and the download of
        # a big input take long on a loaded host
        with keep_lease(store, job_id, claimed.attempt, settings.lease_s):
            storage = storage_for(settings)
            with _local_input(storage, claimed) as path:
                if path is not None and splittable(path, claimed):
                    outcome = start_split(app, store, storage, claimed, path)
                    if outcome is not None:
                        return outcome
    supervisor.run(claimed)
    after = store.get(job_id)
    if after is not None and after.status == JobStatus.QUEUED:
        send_job(app, job_id)  # the attempt was lost: the next one may run on any worker
    return after.status.value if after is not None else "deleted"


def planned_layers(record: JobRecord) -> int:
    """The number of layers of the job's plan, as planned at submission.

    The API stores the pipeline's own plan on the job (``layers_total``, see
    ``service.workers.inspect``); a job stored before that was recorded has none and
    runs unsplit.
    """
    return record.layers_total or 0


@contextmanager
def _local_input(storage: ObjectStore, record: JobRecord) -> Iterator[Path | None]:
    """The job's input as a local file; None when it is gone (the job process fails it)."""
    try:
        with storage.local_path(record.input_path) as path:
            yield path
    except FileNotFoundError:
        yield None


def splittable(path: Path, record: JobRecord) -> bool:
    """False for a mesh: its exact sections are computed in one pass, so it runs whole
    (an unreadable input is left to the job process, which fails it with its message)."""
    from slicer_core.io import input_kind

    try:
        kind = input_kind(
            path,
            format=record.input_format,
            as_points=bool(record.parameter_values.get("as_points", False)),
        )
    except Exception:
        return False
    return kind == "points"


# ---- split jobs ---------------------------------------------------------------------


@contextmanager
def keep_lease(store: JobStore, job_id: str, attempt: int, lease_s: float) -> Iterator[None]:
    """Renew the attempt's lease from a thread while the body runs (at once, then every
    third of the lease, at most a second apart)."""
    stop = threading.Event()

    def renew() -> None:
        while True:
            try:
                renew_lease(store, job_id, attempt, lease_s)
            except Exception:
                log.exception("could not renew a lease")
            if stop.wait(min(lease_s / 3, 1.0)):
                return

    thread = threading.Thread(target=renew, name="slicer-lease", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(5)


def _fail(store: JobStore, record: JobRecord, attempt: int, error: BaseException) -> None:
    from slicer_core.errors import SlicerError

    if isinstance(error, SlicerError):
        kind, title, detail = type(error).__name__, error.title, str(error)
    else:
        traceback.print_exc()
        kind, title, detail = "InternalError", "Slicing failed", f"{type(error).__name__}: {error}"
    if store.fail(record.id, attempt, error_type=kind, title=title, detail=detail):
        _log_finished(store, record.id)


def _log_finished(store: JobStore, job_id: str) -> None:
    """The lifecycle line of a split job that this task just finished."""
    record = store.get(job_id)
    if record is not None:
        log_finished(record)


def _discard(storage: ObjectStore, prefix: str) -> None:
    """Remove an attempt's files (best effort: a DELETE or the sweeper removes the rest)."""
    try:
        storage.delete_prefix(prefix)
    except Exception:
        log.exception("could not remove an attempt's files", extra={"prefix": prefix})


def start_split(
    app: SlicerCelery, store: JobStore, storage: ObjectStore, record: JobRecord, path: Path
) -> str | None:
    """Plan the claimed attempt once from its input at ``path``, store the plan and the
    band store, and send its layer ranges; None when the job must run unsplit (a cloud
    mostly of repeated points: see ``split.plan_file``)."""
    from celery import group

    from service.farm import split
    from service.farm.app import SLICE_PART
    from slicer_core.parameters import SliceParameters

    settings = app.slicer_settings
    attempt = record.attempt
    folder = split_prefix(record.id, attempt)
    with keep_lease(store, record.id, attempt, settings.lease_s):
        try:
            parameters = SliceParameters(**record.parameter_values, max_layers=settings.max_layers)
            layers = split.plan_file(
                path,
                record.input_format,
                parameters,
                storage,
                folder,
                scratch=Layout(settings.data_dir).tmp,
            )
        except Exception as error:
            log_started(record)
            _discard(storage, attempt_prefix(record.id, attempt))
            _fail(store, record, attempt, error)
            return "failed"
    if layers is None:
        _discard(storage, attempt_prefix(record.id, attempt))
        return None
    log_started(record)
    parts = split.ranges(layers, settings.split_layers)
    # from now on the reconciler renews the lease while parts wait in the broker
    # (service.farm.dispatch), and each running part renews it (keep_lease)
    if not set_total(store, record.id, attempt, layers, len(parts)):
        _discard(storage, attempt_prefix(record.id, attempt))
        return "superseded"
    signatures = [
        app.signature(SLICE_PART, args=(record.id, attempt, first, stop)) for first, stop in parts
    ]
    group(signatures).apply_async()
    log.info("job split", extra={"job_id": record.id, "attempt": attempt, "parts": len(parts)})
    return f"split into {len(parts)}"


class _Stop(Exception):
    """Leave a part between layers: the attempt is stale or cancelled."""


def slice_part(app: SlicerCelery, job_id: str, attempt: int, first: int, stop: int) -> str:
    """Task body of ``slicer.slice_part``: layers ``first .. stop - 1`` of one attempt."""
    from service.farm import split

    settings = app.slicer_settings
    store = store_for(settings)
    storage = storage_for(settings)
    if not renew_lease(store, job_id, attempt, settings.lease_s):  # first: out of the broker
        return "stale"
    record = store.get(job_id)
    if record is None or record.status != JobStatus.RUNNING or record.attempt != attempt:
        return "stale"
    folder = split_prefix(job_id, attempt)
    if not split.plan_saved(storage, folder):
        return "stale"  # the attempt's files are gone: a later attempt owns the job
    try:  # a marker per part: finding it means an earlier delivery lost its worker
        storage.put(split.started_key(folder, first), b"", exclusive=True)
    except FileExistsError:
        status = store.settle_lost(
            job_id,
            attempt,
            "WorkerLost",
            max_attempts=settings.max_attempts,
            detail=f"a worker slicing layers {first}..{stop - 1} was lost on attempt {attempt}",
        )
        if status == JobStatus.QUEUED:
            send_job(app, job_id)
        return f"lost; {status}"
    part_started(store, job_id, attempt)
    hooks = FaultHooks.parse(record.test_hook if settings.test_hooks else None)

    def progress(index: int) -> None:
        if store.cancel_requested(job_id, attempt):
            if store.cancelled(job_id, attempt):
                _log_finished(store, job_id)
            raise _Stop
        if index < stop - 1 and add_progress(store, job_id, attempt) is None:
            raise _Stop
        hooks.on_layer(attempt, index - first + 1)

    with keep_lease(store, job_id, attempt, settings.lease_s):
        try:
            plan, meta = split.part_plan(storage, folder, first, stop)  # its bands only
            layers = split.slice_range(plan, first, stop, progress=progress)
            split.save_part(storage, folder, first, layers)
        except _Stop:
            return "stopped"
        except Exception as error:
            _fail(store, record, attempt, error)
            return "failed"
        done = add_progress(store, job_id, attempt)  # the part's last layer, once saved
        if done is None:
            return "stale"
        if done < plan.layers:
            return "part done"
        return _merge(store, storage, record, attempt, plan.resolved, meta)


def _merge(
    store: JobStore,
    storage: ObjectStore,
    record: JobRecord,
    attempt: int,
    resolved: object,
    meta: dict[str, object],
) -> str:
    """Every part is saved: write the result files and commit the attempt."""
    from service.farm import split
    from service.results import write_result_files

    folder = attempt_prefix(record.id, attempt)
    merging = time.perf_counter()
    try:
        layers = split.load_parts(storage, split_prefix(record.id, attempt))
        result = split.merge(resolved, layers)  # type: ignore[arg-type]
        current = store.get(record.id)
        started = (current.attempt_started_at if current else None) or time.time()
        read_s = float(meta["read_s"])  # type: ignore[arg-type]
        elapsed = time.time() - started
        source = meta["source"]
        etag = write_result_files(
            storage,
            folder,
            result,
            source=source,  # type: ignore[arg-type]
            seconds={"read": read_s, "slice": max(0.0, elapsed - read_s)},
        )
    except Exception as error:
        _fail(store, record, attempt, error)
        return "failed"
    merge_s = round(time.perf_counter() - merging, 3)
    log.info("parts merged", extra={"job_id": record.id, "attempt": attempt, "merge_s": merge_s})
    _discard(storage, split_prefix(record.id, attempt))
    committed = store.succeed(
        record.id,
        attempt,
        result_path=folder.rstrip("/"),
        etag=etag,
        seconds=elapsed,
        warnings=len(result.warnings),
    )
    if not committed:
        _discard(storage, folder)
        return "superseded"
    _log_finished(store, record.id)
    return "succeeded"
