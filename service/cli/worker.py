"""The ``slicer worker`` subcommand: a Celery worker of a farm (settings from SLICER_*)."""

from __future__ import annotations

import argparse
import os
import socket
from typing import Any

from service.cli.arguments import load_settings, positive_int


def add_parser(sub: Any) -> None:
    """Register the subcommand on the CLI's subparsers."""
    parser: argparse.ArgumentParser = sub.add_parser(
        "worker",
        help="run a Celery worker that slices jobs of a farm (SLICER_QUEUE=celery)",
        description="Run a Celery worker: it takes jobs from SLICER_BROKER_URL and runs them "
        "against the job store at SLICER_DATABASE_URL and the result store (SLICER_STORAGE_URL, "
        "an S3 bucket; unset: SLICER_DATA_DIR, shared with the API).",
    )
    parser.add_argument(
        "--concurrency",
        type=positive_int,
        default=None,
        metavar="N",
        help="jobs (or layer ranges) at a time (default: the CPUs it may use)",
    )
    parser.add_argument("--hostname", default=None, help="worker name (default: slicer@HOST:PID)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Start the worker; returns when it stops (SIGTERM: warm shutdown)."""
    from celery.signals import worker_process_init

    from service.farm.app import JOBS_QUEUE, PARTS_QUEUE, create_celery, prepare_worker_process
    from service.files import Layout
    from service.logs import configure_logging
    from slicer_core.forked import usable_cpus

    settings = load_settings()
    configure_logging(settings.log_level)
    scratch = Layout(settings.data_dir)  # this host's temp folder (downloads of an S3 store)
    scratch.create()
    scratch.sweep_tmp(settings.job_timeout_s + 3600)  # left by a killed worker
    warm_kernels()
    app = create_celery(settings)
    worker_process_init.connect(prepare_worker_process, weak=False)
    hostname = args.hostname or f"slicer@{socket.gethostname()}:{os.getpid()}"
    argv = [
        "worker",
        f"--concurrency={args.concurrency or usable_cpus()}",
        f"--queues={JOBS_QUEUE},{PARTS_QUEUE}",
        f"--hostname={hostname}",
        f"--loglevel={settings.log_level}",
        "--pool=prefork",
        "--without-gossip",
        "--without-mingle",
    ]
    app.worker_main(argv)
    return 0


def warm_kernels() -> None:
    """Compile or load every kernel before taking tasks: the pool processes forked from
    this one start with them in memory, so no task (a split job's part) pays for it."""
    import logging

    from slicer_core.kernels import warm_up

    report = warm_up()
    logging.getLogger("slicer.warmup").info(
        "kernels ready: %s", report.summary(), extra={"warmup_seconds": round(report.seconds, 3)}
    )
