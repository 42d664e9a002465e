"""The ``slicer slice`` subcommand: read a cloud, slice it, write the result files."""

from __future__ import annotations

import argparse
import contextlib
import errno
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, TextIO

from service.cli.arguments import positive_float
from service.cli.options import add_parameter_options, parameter_values
from slicer_core.errors import ParameterError
from slicer_core.export.table import DEFAULT_PIXEL_SIZE
from slicer_core.io.detect import FORMATS
from slicer_core.parameters import SliceParameters

_BAR_WIDTH = 30
_MAX_WARNINGS = 5  # warnings printed on stderr; the result JSON holds them all
_PLAIN_STEPS = 4  # without a terminal, print the bar at 0, 25, 50, 75 and 100 %


def add_parser(sub: Any) -> None:
    """Register the subcommand on the CLI's subparsers."""
    parser: argparse.ArgumentParser = sub.add_parser(
        "slice",
        help="slice a point cloud or a mesh into layers of contours",
        description="Slice a point cloud into per-layer contours and write the result JSON "
        "(schema slicer-result/1). Geometric options default to values derived from the "
        "point spacing and the layer thickness; the values used are in the result.",
    )
    parser.add_argument(
        "file", metavar="FILE", help="the point cloud (PLY, PCD, XYZ/CSV, ...) or mesh (STL, ...)"
    )
    parser.add_argument(
        "-o", "--output", required=True, type=Path, metavar="RESULT.json", help="result JSON"
    )
    add_parameter_options(parser)
    _add_export_options(parser)
    parser.add_argument(
        "--format",
        type=str.lower,
        choices=FORMATS,
        metavar="F",
        help=f"input format, one of {', '.join(FORMATS)} (default: detected)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress or summary on stderr")
    parser.set_defaults(run=run, slice_parser=parser)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; return the exit code.

    Raises
    ------
    SystemExit
        Exit code 2 with argparse's usage and one error line on a bad argument, including
        a value that `SliceParameters` refuses (``--layers 0``, a zero build direction).
    SlicerError
        An unreadable cloud, or a plan the cloud makes invalid (one line, exit 1).
    OSError
        A file that cannot be read or written (one line, exit 1).
    """
    from slicer_core.export import ExportOptions, source_of
    from slicer_core.io import load_input
    from slicer_core.mesh import Mesh
    from slicer_core.slicing import slice_input

    parameters = _parameters(args)
    _check_outputs(args)
    stderr: TextIO = sys.stderr

    if _banded(args, parameters):
        result, source, read_seconds, slice_seconds = _slice_banded(args, parameters, stderr)
    else:
        started = time.perf_counter()
        loaded = load_input(args.file, format=args.format, as_points=parameters.as_points)
        read_seconds = time.perf_counter() - started

        warm_if_cold(stderr, quiet=args.quiet, mesh=isinstance(loaded, Mesh))
        bar = ProgressBar(stderr, enabled=not args.quiet)
        started = time.perf_counter()
        try:
            result = slice_input(loaded, parameters, progress=bar, processes=_processes())
        finally:
            bar.close()
        slice_seconds = time.perf_counter() - started
        source = source_of(loaded)
        del loaded  # the exports need the result only

    seconds = {"read": read_seconds, "slice": slice_seconds}
    options = ExportOptions(source=source, seconds=seconds, pixel_size=args.pixel_size)
    written, failures = _write_exports(args, result, options)

    if not args.quiet:
        print_warnings(result.warnings, stderr)
        metrics = result.metrics
        error = "n/a" if not math.isfinite(metrics.mean_error) else f"{metrics.mean_error:.4g}"
        print(
            f"slicer: {metrics.layers} layers, {metrics.contours} contours, mean error {error} "
            f"(read {read_seconds:.2f} s, slice {slice_seconds:.2f} s); "
            f"wrote {', '.join(str(path) for path in written)}",
            file=stderr,
        )
    for flag, message in failures:  # the other files are written: one line each, exit 1
        print(f"slicer: error: {flag}: {message}", file=stderr)
    return 1 if failures else 0


def _banded(args: argparse.Namespace, parameters: SliceParameters) -> bool:
    """Whether to slice band by band from a sorted store on disk: a point cloud file of
    at least ``BANDED_BYTES`` (a mesh is sliced whole; a smaller cloud in memory)."""
    from slicer_core.io.banded import BANDED_BYTES, is_banded

    return is_banded(
        args.file, format=args.format, as_points=parameters.as_points, threshold=BANDED_BYTES
    )


def _slice_banded(
    args: argparse.Namespace, parameters: SliceParameters, stderr: TextIO
) -> tuple[Any, dict[str, Any], float, float]:
    """Slice a big cloud band by band: (result, source, read seconds, slice seconds).

    "read" is the streaming of the file into the sorted store (in a temporary folder,
    removed afterwards); "slice" the plan and the layers.
    """
    from slicer_core.io.banded import slice_file

    bar = ProgressBar(stderr, enabled=not args.quiet)
    clock = {"start": time.perf_counter(), "read": 0.0}

    def stored() -> None:  # the file is in the store: the kernels, then the layers
        clock["read"] = time.perf_counter() - clock["start"]
        warm_if_cold(stderr, quiet=args.quiet)
        clock["start"] = time.perf_counter()

    try:
        result, source = slice_file(
            args.file,
            parameters,
            format=args.format,
            progress=bar,
            stored=stored,
            processes=_processes(),
        )
    finally:
        bar.close()
    return result, source, clock["read"], time.perf_counter() - clock["start"]


def _processes() -> int:
    """How many processes slice a cloud's layers: one per CPU this process may use, at
    most ``MAX_THREADS`` (the CLI runs no other threads, so it may fork them)."""
    from slicer_core.forked import usable_cpus
    from slicer_core.pipeline import MAX_THREADS

    return max(1, min(usable_cpus(), MAX_THREADS))


def _add_export_options(parser: argparse.ArgumentParser) -> None:
    """``--NAME FILE`` for every export of the table but the JSON (that is ``-o``)."""
    from slicer_core.export.table import EXPORTS

    for entry in EXPORTS:
        if entry.name != "json":
            parser.add_argument(
                f"--{entry.name}",
                dest=_dest(entry.name),
                type=Path,
                metavar=f"FILE.{entry.extension}",
                help=f"also write {entry.title[0].lower()}{entry.title[1:]}",
            )
    parser.add_argument(
        "--pixel-size",
        type=positive_float,
        default=DEFAULT_PIXEL_SIZE,
        metavar="MM",
        help=f"pixel side of the --png-zip masks in mm (default {DEFAULT_PIXEL_SIZE:g})",
    )


def _dest(name: str) -> str:
    return "export_" + name.replace("-", "_")


def _outputs(args: argparse.Namespace) -> dict[str, Path]:
    """The files asked for, by export name (``json`` is ``-o``)."""
    from slicer_core.export.table import EXPORTS

    paths = {"json": args.output}
    for entry in EXPORTS[1:]:
        path = getattr(args, _dest(entry.name))
        if path is not None:
            paths[entry.name] = path
    return paths


def _write_exports(
    args: argparse.Namespace, result: Any, options: Any
) -> tuple[list[Path], list[tuple[str, str]]]:
    """Write every export asked for; the ones that cannot be made are reported, not fatal."""
    from slicer_core.errors import SlicerError
    from slicer_core.export.table import export_named

    written: list[Path] = []
    failures: list[tuple[str, str]] = []
    for name, path in _outputs(args).items():
        try:
            data = export_named(name).write(result, options)
        except SlicerError as error:
            failures.append(("-o" if name == "json" else f"--{name}", str(error)))
            continue
        write_atomically(path, data)
        written.append(path)
    return written, failures


def print_warnings(warnings: tuple[str, ...], stream: TextIO) -> None:
    """Each warning as one ``slicer: warning: ...`` line, at most ``_MAX_WARNINGS``."""
    for warning in warnings[:_MAX_WARNINGS]:
        print(f"slicer: warning: {warning}", file=stream)
    if len(warnings) > _MAX_WARNINGS:
        print(f"slicer: ... and {len(warnings) - _MAX_WARNINGS} more warnings", file=stream)


def warm_if_cold(stream: TextIO, *, quiet: bool, mesh: bool = False) -> None:
    """Compile the kernels a slice of this kind of input (a ``mesh``, or a cloud) uses
    first when numba's cache lacks one (the first slice of the kind after an install or
    upgrade), saying so once on ``stream`` (unless ``quiet``) with the time it took;
    with a warm cache do nothing and say nothing.

    All those of the kind, not only those this slice's options reach: then every later
    slice of the kind starts warm. Only those of the kind: a mesh slice (a few kernels)
    does not wait a minute for the cloud pipeline's.
    """
    from slicer_core.kernels import Kind, cache_is_cold, warm_up

    kind: Kind = "mesh" if mesh else "cloud"
    if not cache_is_cold(kind):
        return
    if not quiet:
        print(
            "slicer: compiling the slicing kernels on first use (once per install) ...",
            file=stream,
            flush=True,
        )
    report = warm_up(kind)
    if not quiet:
        print(
            f"slicer: compiled the kernels in {report.seconds:.1f} s; later runs load them "
            f"from {report.cache_dir}",
            file=stream,
            flush=True,
        )


class ProgressBar:
    """A text progress bar for the pipeline's ``progress(layers_done, layers_total)``.

    On a terminal it is redrawn in place (``\\r``); otherwise it prints a few whole
    lines (at 0, 25, 50, 75 and 100 %), so that logs stay short.

    Parameters
    ----------
    stream : text stream
        Where to draw (stderr).
    enabled : bool
        False draws nothing.
    """

    def __init__(self, stream: TextIO, *, enabled: bool = True) -> None:
        self._stream = stream
        self._enabled = enabled
        self._interactive = enabled and _is_tty(stream)
        self._percent = -1
        self._last_step = -1
        self._open_line = False

    def __call__(self, done: int, total: int) -> None:
        """Report ``done`` of ``total`` layers."""
        if not self._enabled:
            return
        fraction = 1.0 if total <= 0 else min(max(done / total, 0.0), 1.0)
        filled = round(fraction * _BAR_WIDTH)
        line = f"slicing [{'#' * filled}{'-' * (_BAR_WIDTH - filled)}] {done}/{total} layers"
        if self._interactive:
            percent = math.floor(100 * fraction)
            if percent != self._percent or done == total:  # at most ~100 redraws
                self._stream.write("\r" + line)
                self._stream.flush()
                self._percent = percent
                self._open_line = True
            return
        step = math.floor(fraction * _PLAIN_STEPS)
        if step > self._last_step:
            self._last_step = step
            self._stream.write(line + "\n")
            self._stream.flush()

    def close(self) -> None:
        """End an in-place line so that what follows starts on a new line."""
        if self._open_line:
            self._stream.write("\n")
            self._stream.flush()
            self._open_line = False


def write_atomically(path: Path, text: str | bytes) -> None:
    """Write ``text`` (str as UTF-8) to ``path`` through a temporary file in the same folder.

    The file appears whole or not at all: a failure (or an interrupt) removes the
    temporary file and leaves any previous ``path`` untouched.

    Raises
    ------
    OSError
        Naming ``path`` when its folder is missing or not writable.
    """
    folder = path.parent
    try:
        handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=folder)
    except OSError as error:
        raise OSError(error.errno, error.strerror, str(path)) from None
    try:
        with os.fdopen(handle, "wb") as file:
            file.write(text.encode() if isinstance(text, str) else text)
            file.flush()
            os.fsync(file.fileno())
        os.chmod(temporary, 0o666 & ~_umask())
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise


def _parameters(args: argparse.Namespace) -> SliceParameters:
    """The slicing parameters asked for.

    `SliceParameters` owns the rules; a value it refuses is a bad argument, reported as
    argparse reports one (usage, then ``slicer slice: error: ...``, exit code 2).
    """
    try:
        return SliceParameters(**parameter_values(args))
    except ParameterError as error:
        parser: argparse.ArgumentParser = args.slice_parser
        parser.error(str(error))


def _check_outputs(args: argparse.Namespace) -> None:
    """The output paths, checked before any work: distinct, not the input, folders exist."""
    parser: argparse.ArgumentParser = args.slice_parser
    outputs = list(_outputs(args).values())
    resolved = [p.resolve() for p in outputs]
    if len(set(resolved)) != len(resolved):
        parser.error("the output options (-o, --svg, --cli, ...) must name different files")
    if Path(args.file).resolve() in resolved:
        parser.error("an output file must not be the input FILE")
    for path in outputs:
        folder = path.parent
        if not folder.is_dir():
            raise FileNotFoundError(errno.ENOENT, "output folder does not exist", str(folder))
        if path.is_dir():
            raise IsADirectoryError(errno.EISDIR, "output is a folder, not a file", str(path))


def _is_tty(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
