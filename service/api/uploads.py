"""Stream a multipart upload to disk in chunks, hashing and counting, with a hard size limit."""

from __future__ import annotations

import hashlib
import os
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import anyio
from python_multipart.exceptions import MultipartParseError
from python_multipart.multipart import MultipartParser, parse_options_header
from starlette.requests import ClientDisconnect, Request

from service.api.problems import ProblemError, field_error
from service.files import safe_suffix

FLUSH_BYTES = 1 << 20  # write to disk (in a thread) once this much is buffered
MULTIPART_OVERHEAD = 1 << 20  # allowance for boundaries, headers and the text fields


@dataclass
class Upload:
    """A received upload: the file (fsynced, in the temp folder) and the text fields."""

    path: Path | None = None
    filename: str = ""
    size: int = 0
    sha256: str = ""
    fields: dict[str, str] = field(default_factory=dict)


class _Receiver:
    """The parser's callbacks: route each part to the file sink or a small text buffer."""

    def __init__(self, tmp_dir: Path, max_file_bytes: int, text_fields: frozenset[str]) -> None:
        self.tmp_dir = tmp_dir
        self.max_file_bytes = max_file_bytes
        self.text_fields = text_fields
        self.upload = Upload()
        self.hasher = hashlib.sha256()
        self.handle: IO[bytes] | None = None
        self.pending = bytearray()
        self._header_field = bytearray()
        self._header_value = bytearray()
        self._headers: dict[bytes, bytes] = {}
        self._part: str | None = None  # "file", a text field name, or None
        self._text = bytearray()

    def callbacks(self) -> Any:
        return {
            "on_part_begin": self._part_begin,
            "on_header_field": lambda d, s, e: self._header_field.extend(d[s:e]),
            "on_header_value": lambda d, s, e: self._header_value.extend(d[s:e]),
            "on_header_end": self._header_end,
            "on_headers_finished": self._headers_finished,
            "on_part_data": self._part_data,
            "on_part_end": self._part_end,
        }

    def _part_begin(self) -> None:
        self._headers = {}
        self._part = None

    def _header_end(self) -> None:
        self._headers[bytes(self._header_field).lower()] = bytes(self._header_value)
        self._header_field.clear()
        self._header_value.clear()

    def _headers_finished(self) -> None:
        _, options = parse_options_header(self._headers.get(b"content-disposition", b""))
        name = options.get(b"name", b"").decode("utf-8", "replace")
        if name == "file":
            if self.upload.path is not None:
                raise field_error(["body", "file"], "send exactly one file")
            filename = options.get(b"filename", b"").decode("utf-8", "replace")
            if any(ord(char) < 32 or ord(char) == 127 for char in filename):
                # a NUL cannot be stored in PostgreSQL text; no control character is a name
                raise field_error(["body", "file"], "the filename contains control characters")
            self.upload.filename = Path(filename).name[:255]
            suffix = safe_suffix(self.upload.filename)  # readers fall back on the extension
            self.upload.path = self.tmp_dir / f"upload-{uuid.uuid4().hex}{suffix}"
            self.handle = open(self.upload.path, "wb")  # noqa: SIM115 (closed in finish/abort)
            self._part = "file"
        elif name in self.text_fields:
            self._part, self._text = name, bytearray()
        else:
            raise field_error(["body", name or "?"], "unexpected form field")

    def _part_data(self, data: bytes, start: int, end: int) -> None:
        if self._part == "file":
            self.upload.size += end - start
            if self.upload.size > self.max_file_bytes:
                raise ProblemError(
                    413,
                    f"the file exceeds max_upload_bytes={self.max_file_bytes}",
                    title="Upload too large",
                )
            self.pending.extend(data[start:end])
        elif self._part is not None:
            self._text.extend(data[start:end])
            if len(self._text) > 65536:
                raise field_error(["body", self._part], "longer than 65536 bytes")

    def _part_end(self) -> None:
        if self._part not in (None, "file"):
            try:
                self.upload.fields[self._part] = self._text.decode("utf-8")
            except UnicodeDecodeError:
                raise field_error(["body", self._part], "not UTF-8 text") from None
        self._part = None

    def flush(self) -> None:
        """Write and hash what is buffered (called in a worker thread)."""
        if self.handle is not None and self.pending:
            chunk = bytes(self.pending)
            self.pending.clear()
            self.hasher.update(chunk)
            self.handle.write(chunk)

    def finish(self) -> None:
        """Flush, fsync and close the file (in a worker thread)."""
        self.flush()
        if self.handle is not None:
            self.handle.flush()
            os.fsync(self.handle.fileno())
            self.handle.close()
            self.handle = None
        self.upload.sha256 = self.hasher.hexdigest()

    def abort(self) -> None:
        """Close and delete a partial file (also when closing fails: a full disk)."""
        try:
            if self.handle is not None:
                handle, self.handle = self.handle, None
                handle.close()
        except OSError:
            pass
        finally:
            if self.upload.path is not None:
                self.upload.path.unlink(missing_ok=True)


async def receive_upload(
    request: Request, *, tmp_dir: Path, max_file_bytes: int, text_fields: frozenset[str]
) -> Upload:
    """Read a ``multipart/form-data`` body as it arrives; 413 as soon as the file is too big.

    The ``Content-Length`` is checked first, so an oversized declared body is refused
    before a byte of it is read.
    """
    content_type, options = parse_options_header(request.headers.get("content-type", ""))
    boundary = options.get(b"boundary")
    if content_type != b"multipart/form-data" or not boundary:
        raise ProblemError(
            415, "send multipart/form-data with a 'file' part", title="Unsupported media type"
        )
    declared = request.headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > max_file_bytes + MULTIPART_OVERHEAD:
        raise ProblemError(
            413,
            f"the request body exceeds max_upload_bytes={max_file_bytes}",
            title="Upload too large",
        )
    receiver = _Receiver(tmp_dir, max_file_bytes, text_fields)
    try:
        parser = MultipartParser(boundary, receiver.callbacks())
        async for chunk in request.stream():
            parser.write(chunk)
            if len(receiver.pending) >= FLUSH_BYTES:
                await anyio.to_thread.run_sync(receiver.flush)
        parser.finalize()
        await anyio.to_thread.run_sync(receiver.finish)
    except MultipartParseError as error:
        receiver.abort()
        raise ProblemError(400, f"malformed multipart body: {error}", title="Bad request") from None
    except ClientDisconnect:
        receiver.abort()
        raise ProblemError(400, "the client left during the upload", title="Bad request") from None
    except BaseException:
        receiver.abort()
        raise
    if receiver.upload.path is None:
        raise field_error(["body", "file"], "Field required", "missing")
    return receiver.upload
