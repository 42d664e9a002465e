"""Check result documents against ``openapi/slicer-result.schema.json`` (strict: no extra key).

``tests/conftest.py`` runs `ResultChecker` over every result document the tests write
(files under pytest's temporary folders) or fetch (any httpx response), so every result
the CLI and the API produce in the suite is checked.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import re
import time
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

from jsonschema import Draft202012Validator
from jsonschema.exceptions import ValidationError, best_match

SCHEMA_PATH = Path(__file__).resolve().parent.parent / "openapi" / "slicer-result.schema.json"
_TAG = re.compile(rb'"schema"\s*:\s*"slicer-result/1"')
_SNIFF = 4096  # the writers put the tag first
HOW_TO_FIX = (
    "if the writer (slicer_core/export/json_format.py) is right, declare the key in "
    "service/api/result_models.py, then run `python -m service.openapi` to regenerate "
    "openapi/openapi.json and openapi/slicer-result.schema.json"
)


def strict(schema: dict[str, Any]) -> dict[str, Any]:
    """The schema with ``additionalProperties: false`` on every object that lists properties.

    The published schema lets clients meet keys added later; the tests refuse any key the
    schema does not declare, so the schema cannot fall behind the writer.
    """
    schema = copy.deepcopy(schema)

    def visit(node: Any) -> None:
        if isinstance(node, dict):
            if "properties" in node:
                node["additionalProperties"] = False
            for value in node.values():
                visit(value)
        elif isinstance(node, list):
            for value in node:
                visit(value)

    visit(schema)
    return schema


@cache
def validator() -> Draft202012Validator:
    """The strict validator of the committed schema file."""
    schema = json.loads(SCHEMA_PATH.read_text())
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(strict(schema))


class ResultSchemaError(AssertionError):
    """A result document that does not match ``slicer-result.schema.json``."""


def check_document(document: Any, where: str) -> None:
    """Raise `ResultSchemaError` naming each violation (its JSON path) of the document."""
    # best_match: the branch of an anyOf (source or null) that explains the error
    errors = [best_match([error]) for error in validator().iter_errors(document)]
    errors.sort(key=lambda error: error.json_path)
    if errors:
        lines = [f"{where} does not match {SCHEMA_PATH.name}:"]
        lines += [f"  at {_path(error)}: {error.message}" for error in errors[:10]]
        if len(errors) > 10:
            lines.append(f"  ... and {len(errors) - 10} more")
        if any(error.validator == "additionalProperties" for error in errors):
            lines.append(f"  (an undeclared key: {HOW_TO_FIX})")
        else:
            lines.append(f"  (either the writer broke the contract, or {HOW_TO_FIX})")
        raise ResultSchemaError("\n".join(lines))


def _path(error: ValidationError) -> str:
    return error.json_path


def _no_constant(name: str) -> None:
    raise ValueError(f"{name} is not JSON")


def tagged(head: bytes) -> bool:
    """Whether these first bytes of a JSON text are those of a ``slicer-result/1`` document."""
    return head.lstrip()[:1] == b"{" and _TAG.search(head[:_SNIFF]) is not None


@dataclass
class ResultChecker:
    """Checks each distinct result document once; counts what it checked."""

    seen: dict[tuple[str, int, int], None] = field(default_factory=dict)
    digests: dict[str, int] = field(default_factory=dict)  # sha256 -> size in bytes
    documents: int = 0
    bytes: int = 0
    seconds: float = 0.0

    def check_bytes(self, body: bytes, where: str) -> None:
        """Check a document's text (once per distinct text)."""
        digest = hashlib.sha256(body).hexdigest()
        if digest in self.digests:
            return
        started = time.perf_counter()
        try:
            document = json.loads(body, parse_constant=_no_constant)
        except ValueError as error:
            raise ResultSchemaError(
                f"{where} is tagged slicer-result/1 but not JSON: {error}"
            ) from None
        try:
            check_document(document, where)
        finally:
            self.seconds += time.perf_counter() - started
        self._count(digest, len(body))

    def merge(self, digests: dict[str, int], seconds: float) -> None:
        """Add what another process's checker checked (a pytest-xdist worker's)."""
        for digest, size in digests.items():
            if digest not in self.digests:
                self._count(digest, size)
        self.seconds += seconds

    def _count(self, digest: str, size: int) -> None:
        self.digests[digest] = size
        self.documents += 1
        self.bytes += size

    def check_tree(self, root: Path) -> None:
        """Check every result document file under ``root`` not checked as it is now."""
        for folder, _, names in os.walk(root):
            for name in names:
                if name.endswith(".json"):
                    self._check_file(Path(folder) / name)

    def _check_file(self, path: Path) -> None:
        try:
            status = path.stat()
            key = (str(path), status.st_mtime_ns, status.st_size)
            if key in self.seen:
                return
            with open(path, "rb") as handle:
                head = handle.read(_SNIFF)
                body = head + handle.read() if tagged(head) else None
        except FileNotFoundError:  # removed meanwhile (a job deleted by its test)
            return
        if body is not None:
            self.check_bytes(body, str(path))
        self.seen[key] = None
