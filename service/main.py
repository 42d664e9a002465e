"""``create_app(settings)``: the FastAPI app, its lifespan (store, supervisor, webhook
deliverer) and routers."""

from __future__ import annotations

import asyncio
import gc
import logging
import multiprocessing.forkserver
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import anyio
from fastapi import APIRouter, Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.utils import get_openapi

from service.api.deps import get_owner
from service.api.middleware import RequestContextMiddleware, route_templates
from service.api.problems import install_problem_handlers, problem_responses, use_problem_media_type
from service.api.routes import events, health, jobs, points, results
from service.api.routes.docs import install_docs
from service.api.routes.viewer import install_viewer
from service.cli import package_version
from service.files import Layout
from service.metrics import Metrics
from service.retention import Sweeper
from service.settings import Settings
from service.storage import open_storage
from service.store import JobStore
from service.webhooks.deliverer import Deliverer
from service.workers.readiness import KernelReadiness
from service.workers.supervisor import Supervisor, process_context

API_VERSION = "1.0.0"
log = logging.getLogger("slicer.api")


async def _sweep(sweeper: Sweeper, interval_s: float) -> None:
    """Run the sweeper (expired results, temp files left by a crash) at startup, then
    every ``interval_s``."""
    while True:
        try:
            await anyio.to_thread.run_sync(sweeper.sweep)
        except Exception:
            log.exception("sweep failed")
        await asyncio.sleep(interval_s)


def create_app(settings: Settings | None = None, *, run_workers: bool = True) -> FastAPI:
    """Build the service. ``run_workers=False`` serves the API without a supervisor."""
    settings = settings if settings is not None else Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        layout = Layout(settings.data_dir)
        layout.create()
        storage = await anyio.to_thread.run_sync(open_storage, settings)
        store = JobStore(settings.resolved_database_url)
        metrics = Metrics(store, version=package_version())
        farm = settings.queue == "celery"  # its workers warm their own kernels
        context = process_context(warm=not farm)
        await anyio.to_thread.run_sync(multiprocessing.forkserver.ensure_running)
        kernels = KernelReadiness()
        if farm or not run_workers:
            kernels.mark_ready("kernels run on the farm's workers" if farm else "no workers")
        else:
            kernels.start(context)
        supervisor = dispatcher = None
        if run_workers and farm:
            from service.farm.dispatch import Dispatcher  # Celery is imported only here

            supervisor = dispatcher = Dispatcher(settings, store)
            dispatcher.start()
        elif run_workers:
            supervisor = Supervisor(settings, store, ready=kernels.ready)
            supervisor.start()
        app.state.dispatcher = dispatcher
        app.state.settings = settings
        app.state.layout = layout
        app.state.storage = storage
        app.state.store = store
        app.state.metrics = metrics
        app.state.process_context = context
        app.state.supervisor = supervisor
        app.state.kernels = kernels
        app.state.inspect_limiter = anyio.CapacityLimiter(max(2, settings.workers))
        # webhooks go out from the API process, embedded or farm (claims keep replicas apart)
        deliverer = Deliverer(settings, store, on_outcome=metrics.webhook_attempted)
        deliverer.start()
        app.state.deliverer = deliverer
        # the sweeper runs in each API process (with the reconciler, on a farm)
        sweeper = asyncio.create_task(
            _sweep(Sweeper(settings, store, storage, layout), settings.sweep_interval_s),
            name="slicer-sweeper",
        )
        # startup objects (numpy, numba, pydantic schemas) never die: keep them out of the
        # collector's full passes, which otherwise stall every request for ~0.1 s
        gc.collect()
        gc.freeze()
        try:
            yield
        finally:
            sweeper.cancel()
            await anyio.to_thread.run_sync(deliverer.stop)
            if supervisor is not None:
                await anyio.to_thread.run_sync(supervisor.stop)
            store.close()

    app = FastAPI(
        title="slicer",
        version=API_VERSION,
        summary="Slice 3D point clouds into per-layer printing contours, as jobs over HTTP.",
        lifespan=lifespan,
        docs_url=None,  # install_docs serves them with their assets: no CDN
        redoc_url=None,
    )
    app.state.settings = settings
    install_problem_handlers(app)
    v1 = APIRouter(
        prefix="/v1", dependencies=[Depends(get_owner)], responses=problem_responses(401)
    )
    for module in (jobs, results, points):
        v1.include_router(module.router)
    app.include_router(v1)
    # the events take a stream token instead of the header: each route checks its caller
    app.include_router(events.router, prefix="/v1")
    app.include_router(health.router)
    app.state.route_templates = route_templates(  # the metrics' route labels
        (v1.prefix, jobs.router),
        (v1.prefix, results.router),
        (v1.prefix, points.router),
        ("/v1", events.router),
    )
    install_docs(app)
    install_viewer(app)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=list(settings.cors_origins),
            allow_methods=["GET", "POST", "DELETE"],
            allow_headers=["Authorization", "Content-Type", "Idempotency-Key", "If-None-Match"],
            expose_headers=["Location", "ETag", "Retry-After", "X-Request-ID"],
        )
    app.add_middleware(RequestContextMiddleware)

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(
                title=app.title,
                version=app.version,
                summary=app.summary,
                routes=app.routes,
            )
            app.openapi_schema = use_problem_media_type(schema)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app
