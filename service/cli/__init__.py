"""The ``slicer`` command: ``info``, ``slice``, ``serve`` and ``worker`` subcommands."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from slicer_core.errors import SlicerError


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand (exit code 2 on bad arguments)."""
    from service.cli import info, serve, slice_, worker

    parser = argparse.ArgumentParser(
        prog="slicer", description="Slice 3D point clouds into printing contours."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    info.add_parser(sub)
    slice_.add_parser(sub)
    serve.add_parser(sub)
    worker.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; return the process exit code (0 ok, 1 bad input, 2 bad arguments)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.run(args)
    except SlicerError as error:
        print(f"slicer: error: {error}", file=sys.stderr)
        return 1
    except OSError as error:
        name = getattr(error, "filename", None) or ""
        detail = error.strerror or str(error)
        print(
            f"slicer: error: {name}: {detail}" if name else f"slicer: error: {detail}",
            file=sys.stderr,
        )
        return 1
    except KeyboardInterrupt:
        print("slicer: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
