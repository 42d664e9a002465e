"""The ``slicer info`` subcommand: format, point count, dropped rows, bounds and spacing."""

from __future__ import annotations

import argparse
import json
from typing import Any

from slicer_core.cloud import PointCloud
from slicer_core.errors import PointCloudError
from slicer_core.io.detect import FORMATS


def add_parser(sub: Any) -> None:
    """Register the subcommand on the CLI's subparsers."""
    parser: argparse.ArgumentParser = sub.add_parser(
        "info",
        help="describe a point cloud: format, points, dropped rows, bounds, spacing",
        description="Read a point cloud and print its format, number of points, rows dropped "
        "while reading (by reason), bounding box and point spacing (median nearest-neighbour "
        "distance).",
    )
    parser.add_argument("file", metavar="FILE", help="the point cloud (PLY, PCD, XYZ/CSV, ...)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--format",
        choices=FORMATS,
        metavar="F",
        help=f"force the format instead of detecting it (one of {', '.join(FORMATS)})",
    )
    parser.set_defaults(run=run)


def describe(cloud: PointCloud) -> dict[str, Any]:
    """The facts ``slicer info`` prints, as a JSON-ready dict.

    ``spacing`` is None when the cloud has fewer than two distinct points.
    """
    from slicer_core.spacing import point_spacing  # scipy: not for every slicer command

    try:
        spacing: float | None = point_spacing(cloud.points)
    except PointCloudError:
        spacing = None
    return {
        "file": cloud.name,
        "format": cloud.format,
        "points": len(cloud.points),
        "dropped": cloud.dropped_total,
        "dropped_by_reason": dict(sorted(cloud.dropped.items())),
        "bounds": cloud.bounds.tolist(),
        "spacing": spacing,
    }


def _text(facts: dict[str, Any]) -> str:
    reasons = ", ".join(f"{n} {reason}" for reason, n in facts["dropped_by_reason"].items())
    low, high = facts["bounds"]
    spacing = (
        "n/a (fewer than 2 distinct points)"
        if facts["spacing"] is None
        else (f"{facts['spacing']:.6g}")
    )
    return "\n".join(
        [
            f"file:     {facts['file']}",
            f"format:   {facts['format']}",
            f"points:   {facts['points']}",
            f"dropped:  {facts['dropped']}" + (f" ({reasons})" if reasons else ""),
            "bounds:   min " + " ".join(f"{v:.6g}" for v in low),
            "          max " + " ".join(f"{v:.6g}" for v in high),
            f"spacing:  {spacing}",
        ]
    )


def run(args: argparse.Namespace) -> int:
    """Read ``args.file`` and print its description; 0 on success.

    Unreadable input raises `PointCloudError` or `OSError`, which the CLI turns into
    exit code 1 with a one-line message.
    """
    from slicer_core.io import load_point_cloud

    cloud = load_point_cloud(args.file, format=args.format)
    facts = describe(cloud)
    print(json.dumps(facts) if args.json else _text(facts))
    return 0
