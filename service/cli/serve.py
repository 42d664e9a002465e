"""The ``slicer serve`` subcommand: the HTTP service with its embedded worker pool."""

from __future__ import annotations

import argparse
from typing import Any

from service.cli.arguments import load_settings, port


def add_parser(sub: Any) -> None:
    """Register the subcommand on the CLI's subparsers."""
    parser: argparse.ArgumentParser = sub.add_parser(
        "serve",
        help="run the HTTP service (settings from SLICER_* environment variables)",
        description="Run the HTTP service and its worker pool; settings come from SLICER_*.",
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (127.0.0.1)")
    parser.add_argument("--port", type=port, default=8000, help="port to bind (8000)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Start uvicorn on ``create_app(Settings())``; returns when the server stops."""
    import uvicorn

    from service.logs import configure_logging
    from service.main import create_app

    settings = load_settings()
    configure_logging(settings.log_level)
    uvicorn.run(create_app(settings), host=args.host, port=args.port, **uvicorn_options(settings))
    return 0


def uvicorn_options(settings: Any) -> dict[str, Any]:
    """uvicorn's options of the service (also used by the tests' servers).

    Read timeouts on headers and bodies (``TimedH11Protocol``) close stalled clients,
    and ``limit_concurrency`` caps the connections (and so the descriptors and temp
    files) they can hold: beyond it requests get 503 at once.
    """
    from service.api.protocol import TimedH11Protocol

    return {
        "http": TimedH11Protocol.with_timeouts(settings.header_timeout_s, settings.body_timeout_s),
        "limit_concurrency": settings.max_connections,
        "timeout_keep_alive": 5,
        "log_config": None,
        "access_log": False,
        "timeout_graceful_shutdown": 10,
    }
