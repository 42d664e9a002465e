"""The ``slicer info``  subcommand (being written)."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(sub: Any) -> None:
    """Register the subcommand on the CLI's subparsers."""
    parser: argparse.ArgumentParser = sub.add_parser("info", help="(not yet available)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand."""
    raise SystemExit("slicer: info is not available yet")
