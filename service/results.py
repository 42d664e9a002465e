"""The result files of a finished attempt: JSON (plain and gzip), SVG sheet, CLI text."""

from __future__ import annotations

import gzip
import hashlib
from functools import lru_cache
from pathlib import Path
from typing import Any

from service.files import atomic_write_bytes
from slicer_core.export import cli_text, result_from_json, result_to_json, svg_sheet
from slicer_core.result import SliceResult

RESULT_JSON = "result.json"
RESULT_JSON_GZ = "result.json.gz"
RESULT_SVG = "result.svg"
RESULT_CLI = "result.cli"


def write_result_files(
    folder: Path, result: SliceResult, *, source: dict[str, Any], seconds: dict[str, float]
) -> str:
    """Write every representation of ``result`` into ``folder``; returns the JSON's sha256.

    ``result.json`` is written last: its presence means the folder is complete.
    """
    document = result_to_json(result, source=source, seconds=seconds).encode()
    atomic_write_bytes(folder / RESULT_SVG, svg_sheet(result).encode())
    atomic_write_bytes(folder / RESULT_CLI, cli_text(result).encode())
    atomic_write_bytes(folder / RESULT_JSON_GZ, gzip.compress(document, compresslevel=6, mtime=0))
    atomic_write_bytes(folder / RESULT_JSON, document)
    return hashlib.sha256(document).hexdigest()


@lru_cache(maxsize=8)
def load_result(path: Path) -> SliceResult:
    """The result in ``path`` (files of an attempt never change, so caching is safe)."""
    return result_from_json(path.read_bytes())
