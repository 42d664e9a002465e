"""Exports of a SliceResult: one table (`EXPORTS`) of JSON, SVG, CLI, 3MF, PNG masks, sheet.

Each name is imported from its module when first used, so that writing JSON does not
import the other writers (the CLI's start-up time pays for what it writes only).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from slicer_core.export.cli_format import cli_text
    from slicer_core.export.json_format import (
        SCHEMA,
        result_to_dict,
        result_to_json,
        result_to_json_bytes,
        source_of,
    )
    from slicer_core.export.json_parse import result_from_dict, result_from_json
    from slicer_core.export.masks import png_zip_bytes
    from slicer_core.export.svg import svg_layer, svg_print, svg_sheet
    from slicer_core.export.table import (
        EXPORTS,
        Export,
        ExportOptions,
        export_for_extension,
        export_named,
    )
    from slicer_core.export.threemf import threemf_bytes

_MODULES = {
    "EXPORTS": "table",
    "Export": "table",
    "ExportOptions": "table",
    "SCHEMA": "json_format",
    "cli_text": "cli_format",
    "export_for_extension": "table",
    "export_named": "table",
    "png_zip_bytes": "masks",
    "result_from_dict": "json_parse",
    "result_from_json": "json_parse",
    "result_to_dict": "json_format",
    "result_to_json": "json_format",
    "result_to_json_bytes": "json_format",
    "source_of": "json_format",
    "svg_layer": "svg",
    "svg_print": "svg",
    "svg_sheet": "svg",
    "threemf_bytes": "threemf",
}
__all__ = [
    "EXPORTS",
    "SCHEMA",
    "Export",
    "ExportOptions",
    "cli_text",
    "export_for_extension",
    "export_named",
    "png_zip_bytes",
    "result_from_dict",
    "result_from_json",
    "result_to_dict",
    "result_to_json",
    "result_to_json_bytes",
    "source_of",
    "svg_layer",
    "svg_print",
    "svg_sheet",
    "threemf_bytes",
]


def __getattr__(name: str) -> Any:
    """``slicer_core.export.NAME``: imports NAME's module on first use (PEP 562)."""
    module = _MODULES.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later look-ups do not come here
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
