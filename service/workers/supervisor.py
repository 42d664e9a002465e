"""The supervisor: claims queued jobs and runs each in its own process, with lease and limits."""

from __future__ import annotations

import importlib.util
import logging
import multiprocessing
import os
import signal
import socket
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.context import ForkServerContext
from multiprocessing.process import BaseProcess

from service.settings import Settings
from service.storage import StorageConfig
from service.store import JobRecord, JobStatus, JobStore
from service.store.status import CANCELLED_BY_SUPERVISOR, TIMED_OUT
from service.workers.entry import run_job
from service.workers.lifecycle import log_finished, log_retried, log_started
from service.workers.spec import JobSpec

log = logging.getLogger("slicer.supervisor")

PRELOAD = ["service.workers.runner", "service.workers.inspect", "service.storage.local", "sqlite3"]
# The PostgreSQL driver, preloaded where it is installed (the ``postgres`` extra).
POSTGRES_DRIVER = "psycopg"
WARMUP = "service.workers.warmup"  # preloaded last: compiles or loads the kernels


def preloaded_modules(*, warm: bool = True) -> list[str]:
    """The modules the forkserver imports before it forks any job process: the job's and
    the upload check's code, every input reader, the local result store and the
    database drivers (so that no job imports a module, and no first job compiles its
    bytecode), then the warm-up."""
    from slicer_core.io import reader_modules

    modules = [*PRELOAD, *reader_modules()]
    if importlib.util.find_spec(POSTGRES_DRIVER) is not None:
        modules.append(POSTGRES_DRIVER)
    return [*modules, WARMUP] if warm else modules


def process_context(*, warm: bool = True) -> ForkServerContext:
    """The multiprocessing context of job processes: forkserver, modules preloaded.

    ``warm=False`` leaves the kernels out (an API whose jobs run on a farm).
    """
    context = multiprocessing.get_context("forkserver")
    assert isinstance(context, ForkServerContext)
    context.set_forkserver_preload(preloaded_modules(warm=warm))
    return context


def describe_exit(exitcode: int | None) -> str:
    """``killed by SIGKILL`` / ``exited with status 3``, for error details."""
    if exitcode is None:
        return "did not exit"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exited with status {exitcode} without committing"


@dataclass
class _Attempt:
    """A job process this supervisor started."""

    job_id: str
    attempt: int
    process: BaseProcess
    started: float = field(default_factory=time.monotonic)
    stopping: str | None = None  # "cancel" or "timeout" once the supervisor intervenes
    terminate_at: float | None = None
    kill_at: float | None = None


class Supervisor:
    """Runs up to ``settings.workers`` jobs at once, each in a fresh process.

    The store is the source of truth: a job is claimed by a conditional update, its
    lease is renewed by ``heartbeat`` while this supervisor lives, and jobs whose
    supervisor died are retried once their lease has expired.
    """

    def __init__(
        self,
        settings: Settings,
        store: JobStore,
        *,
        on_finished: Callable[[JobRecord], None] | None = None,
        ready: threading.Event | None = None,
    ) -> None:
        self.settings = settings
        # no job is claimed before this is set (the kernels are warm): see readiness
        self.ready = ready
        self.store = store
        self.storage = StorageConfig.from_settings(settings)  # job processes open it
        self.on_finished = on_finished
        self.owner = f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
        self._context = process_context()
        self._attempts: dict[str, _Attempt] = {}
        # jobs whose lease this supervisor holds: claimed (maybe still starting) or running
        self._leased: set[str] = set()
        self._lease_lock = threading.Lock()
        self._renewer: threading.Thread | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_heartbeat = 0.0
        self.last_tick = 0.0

    # ---- lifetime ----------------------------------------------------------------

    def start(self) -> None:
        """Run the loop in a background thread, and the lease renewals in another."""
        self._renewer = self._start_renewer(self._stop)
        self._thread = threading.Thread(target=self._loop, name="slicer-supervisor", daemon=True)
        self._thread.start()

    # ---- leases ------------------------------------------------------------------
    #
    # Leases are renewed from a thread of their own, not from the loop: the loop can
    # block for seconds (starting a job process on a busy machine, a slow store) and a
    # lease lost that way would retry a live attempt. The thread only renews the jobs
    # this supervisor holds, so a job it lost track of lets its lease expire.

    def _hold(self, job_id: str) -> None:
        with self._lease_lock:
            self._leased.add(job_id)

    def _release(self, job_id: str) -> None:
        with self._lease_lock:
            self._leased.discard(job_id)

    def renew_leases(self) -> int:
        """Renew the lease of every job this supervisor holds; the number renewed."""
        with self._lease_lock:
            held = sorted(self._leased)
        return self.store.heartbeat(self.owner, self.settings.lease_s, job_ids=held)

    def _start_renewer(self, stop: threading.Event) -> threading.Thread:
        period = min(self.settings.lease_s / 3, 1.0)

        def renew() -> None:
            while not stop.wait(period):
                try:
                    self.renew_leases()
                except Exception:
                    log.exception("could not renew the leases")

        thread = threading.Thread(target=renew, name="slicer-leases", daemon=True)
        thread.start()
        return thread

    def stop(self, *, timeout: float = 5.0) -> None:
        """Stop the loop, end running job processes and queue their jobs again."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        for attempt in list(self._attempts.values()):
            attempt.process.terminate()
        for attempt in list(self._attempts.values()):
            attempt.process.join(timeout)
            if attempt.process.is_alive():
                attempt.process.kill()
                attempt.process.join(timeout)
            self.store.requeue(attempt.job_id, attempt.attempt)
            self._release(attempt.job_id)
        self._attempts.clear()
        if self._renewer is not None:
            self._renewer.join(timeout)

    def alive(self) -> bool:
        """Whether the loop is running and has ticked recently."""
        recent = time.monotonic() - self.last_tick < max(5.0, 20 * self.settings.poll_interval_s)
        return self._thread is not None and self._thread.is_alive() and recent

    def run_burst(self, *, timeout: float = 60.0) -> None:
        """Process the queue until it is empty and no job runs, then return (for tests)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.tick()
            idle = not self._attempts and self.store.queued_count() == 0
            if idle and not self.store.expired_leases():
                return
            time.sleep(self.settings.poll_interval_s)
        raise TimeoutError(f"burst did not drain the queue within {timeout} s")

    @property
    def active(self) -> int:
        """Job processes currently running."""
        return len(self._attempts)

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.tick()
            except Exception:  # keep supervising; the store may be briefly unavailable
                log.exception("supervisor tick failed")
            self._stop.wait(self.settings.poll_interval_s)

    # ---- one round ---------------------------------------------------------------

    def tick(self) -> None:
        """Reap, enforce cancel and timeout, renew leases, recover, then fill free slots."""
        self.last_tick = time.monotonic()
        self._reap()
        self._enforce()
        now = time.monotonic()
        if now - self._last_heartbeat >= min(self.settings.lease_s / 3, 1.0):
            self._last_heartbeat = now
            self.renew_leases()  # (also without the renewal thread: run_burst)
            self._recover_expired()
        self._fill()

    def _reap(self) -> None:
        """Settle every attempt whose process has ended.

        An attempt is forgotten only once its outcome is recorded: when the store write
        fails (a full disk, a lost connection) it stays here and is settled again on the
        next tick, so its job can never be left ``running`` with nobody to settle it.
        """
        for job_id, attempt in list(self._attempts.items()):
            if attempt.process.is_alive():
                continue
            attempt.process.join()
            try:
                self._settle(attempt)
            except Exception:
                log.exception(
                    "could not settle a finished job process; retrying",
                    extra={"job_id": job_id, "attempt": attempt.attempt},
                )
                continue
            del self._attempts[job_id]
            self._release(job_id)
            try:
                record = self.store.get(job_id)
                if record is None or record.attempt != attempt.attempt:
                    continue  # deleted, or a later attempt owns the job and will report it
                if record.status.finished:
                    log_finished(record)
                    if self.on_finished:
                        self.on_finished(record)
                elif record.status == JobStatus.QUEUED:
                    log_retried(record, record.error_type or "lost")
            except Exception:
                log.exception("could not report a finished job", extra={"job_id": job_id})

    def _settle(self, attempt: _Attempt) -> None:
        """Decide the fate of a job whose process has ended without committing."""
        record = self.store.get(attempt.job_id)
        if record is None or record.status != JobStatus.RUNNING:
            return
        if record.attempt != attempt.attempt:
            return
        if attempt.stopping == "cancel":
            kind, detail = CANCELLED_BY_SUPERVISOR, "cancelled"
        elif attempt.stopping == "timeout":
            kind = TIMED_OUT
            detail = f"the attempt ran longer than job_timeout_s={self.settings.job_timeout_s}"
        else:
            reason = f"the job process {describe_exit(attempt.process.exitcode)}"
            kind, detail = "ProcessDied", f"{reason} on attempt {attempt.attempt}"
        status = self.store.settle_lost(
            attempt.job_id,
            attempt.attempt,
            kind,
            max_attempts=self.settings.max_attempts,
            detail=detail,
        )
        if kind == "ProcessDied":
            log.warning(
                "job process died",
                extra={"job_id": attempt.job_id, "attempt": attempt.attempt, "then": status},
            )

    def _enforce(self) -> None:
        if not self._attempts:
            return
        now = time.monotonic()
        cancel_asked = {
            record.id
            for record in self.store.running(lease_owner=self.owner)
            if record.cancel_requested_at is not None
        }
        grace = self.settings.cancel_grace_s
        for attempt in self._attempts.values():
            if attempt.stopping is None and attempt.job_id in cancel_asked:
                attempt.stopping, attempt.terminate_at = "cancel", now + grace
            elif attempt.stopping is None and now - attempt.started > self.settings.job_timeout_s:
                attempt.stopping, attempt.terminate_at = "timeout", now
            if attempt.terminate_at is not None and now >= attempt.terminate_at:
                attempt.process.terminate()
                attempt.terminate_at, attempt.kill_at = None, now + max(grace, 1.0)
            elif attempt.kill_at is not None and now >= attempt.kill_at:
                attempt.process.kill()
                attempt.kill_at = None

    def _recover_expired(self) -> None:
        for record in self.store.expired_leases():
            if record.id in self._leased:
                continue  # ours: the renewal just lagged
            status = self.store.settle_lost(
                record.id,
                record.attempt,
                "LeaseExpired",
                max_attempts=self.settings.max_attempts,
                detail=f"the lease of {record.lease_owner} expired on attempt {record.attempt}",
            )
            log.warning("recovered a job with an expired lease", extra={"job_id": record.id})
            if status == JobStatus.QUEUED:
                log_retried(record, "LeaseExpired")
            elif status == JobStatus.FAILED:
                failed = self.store.get(record.id)
                if failed is not None:
                    log_finished(failed)
                    if self.on_finished:
                        self.on_finished(failed)

    def _fill(self) -> None:
        if self.ready is not None and not self.ready.is_set():
            return
        while len(self._attempts) < self.settings.workers and not self._stop.is_set():
            record = self.store.claim_next(self.owner, self.settings.lease_s)
            if record is None:
                return
            self._hold(record.id)
            self._launch(record)

    def _launch(self, record: JobRecord) -> None:
        spec = JobSpec(
            job_id=record.id,
            attempt=record.attempt,
            database_url=self.store.url,
            storage=self.storage,
            input_path=record.input_path,
            input_format=record.input_format,
            parameters=record.parameter_values,
            max_layers=self.settings.max_layers,
            input_name=record.input_name,
            banded_bytes=self.settings.banded_bytes,
            nice=self.settings.job_nice,
            hooks=record.test_hook if self.settings.test_hooks else None,
        )
        process = self._context.Process(
            target=run_job, args=(spec,), name=f"slicer-job-{record.id}", daemon=True
        )
        try:
            process.start()
        except Exception as error:
            log.exception("could not start a job process")
            self.store.fail(
                record.id,
                record.attempt,
                error_type="InternalError",
                title="Could not start the job process",
                detail=str(error),
            )
            self._release(record.id)
            failed = self.store.get(record.id)
            if failed is not None:
                log_finished(failed)
            return
        assert process.pid is not None
        self.store.set_worker_pid(record.id, record.attempt, process.pid)
        self._attempts[record.id] = _Attempt(record.id, record.attempt, process)
        log_started(record)
