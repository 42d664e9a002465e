"""Exports of a SliceResult: JSON (``slicer-result/1``), SVG drawings, CLI text."""

from slicer_core.export.cli_format import cli_text
from slicer_core.export.json_format import SCHEMA, result_to_dict, result_to_json, source_of
from slicer_core.export.json_parse import result_from_dict, result_from_json
from slicer_core.export.svg import svg_layer, svg_sheet

__all__ = [
    "SCHEMA",
    "cli_text",
    "result_from_dict",
    "result_from_json",
    "result_to_dict",
    "result_to_json",
    "source_of",
    "svg_layer",
    "svg_sheet",
]
