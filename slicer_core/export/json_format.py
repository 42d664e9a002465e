"""Write a SliceResult as a ``slicer-result/1`` JSON document (DESIGN §4)."""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from slicer_core.cloud import PointCloud
from slicer_core.parameters import ResolvedParameters
from slicer_core.result import Contour, Layer, SliceResult

SCHEMA = "slicer-result/1"


def source_of(cloud: PointCloud) -> dict[str, Any]:
    """The ``source`` mapping of a result document, taken from the cloud that was sliced.

    Parameters
    ----------
    cloud : PointCloud
        The cloud as read.

    Returns
    -------
    dict
        ``{"format", "points", "dropped", "bounds"}``: ``dropped`` is the total number of
        rows discarded while reading, ``bounds`` the ``(2, 3)`` minimum and maximum corners.
    """
    return {
        "format": cloud.format,
        "points": len(cloud.points),
        "dropped": cloud.dropped_total,
        "bounds": cloud.bounds.tolist(),
    }


def result_to_dict(
    result: SliceResult,
    *,
    source: Mapping[str, Any] | None = None,
    seconds: Mapping[str, float] | None = None,
) -> dict[str, Any]:
    """The ``slicer-result/1`` document of a result, as plain JSON-ready values.

    Parameters
    ----------
    result : SliceResult
        What the pipeline produced.
    source : mapping, optional
        ``{"format", "points", "dropped", "bounds"}`` of the input (see `source_of`);
        written as ``null`` when not given. Extra keys are copied as they are.
    seconds : mapping of str to float, optional
        Wall-clock times by phase, e.g. ``{"read": 0.1, "slice": 1.2}``; ``{}`` when not
        given.

    Returns
    -------
    dict
        Only str, int, float (always finite), bool, None, lists and dicts. Optional
        figures that are not finite (an error mean over no points) become ``None``.

    Raises
    ------
    ValueError
        When a value that must be a number (a height, an area, a coordinate, a
        parameter) is not finite: that is a bug upstream, never written silently.
    """
    metrics = result.metrics
    return {
        "schema": SCHEMA,
        "source": None if source is None else _source(source),
        "parameters": _parameters(result.parameters),
        "layers": [_layer(layer, f"layers[{i}]") for i, layer in enumerate(result.layers)],
        "metrics": {
            "layers": int(metrics.layers),
            "contours": int(metrics.contours),
            "cumulative_error": _optional(metrics.cumulative_error),
            "mean_error": _optional(metrics.mean_error),
            "unscored_layers": int(metrics.unscored_layers),
            "seconds": {} if seconds is None else {k: _optional(v) for k, v in seconds.items()},
        },
        "warnings": [str(warning) for warning in result.warnings],
    }


def result_to_json(
    result: SliceResult,
    *,
    source: Mapping[str, Any] | None = None,
    seconds: Mapping[str, float] | None = None,
) -> str:
    """The ``slicer-result/1`` document as JSON text: one top-level key, one layer a line.

    Parameters and returns as `result_to_dict`; the text ends with a newline, never holds
    ``NaN`` or ``Infinity``, and floats keep their exact value (shortest round-trip form).
    """
    data = result_to_dict(dataclasses.replace(result, layers=()), source=source, seconds=seconds)
    lines = []
    for key, value in data.items():
        if key == "layers" and result.layers:
            body = ",\n".join(f"    {line}" for line in _layer_texts(result.layers))
            lines.append(f"  {_dumps(key)}: [\n{body}\n  ]")
        else:
            lines.append(f"  {_dumps(key)}: {_dumps(value)}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def _dumps(value: Any) -> str:
    return json.dumps(value, allow_nan=False, separators=(", ", ": "))


def _parameters(parameters: ResolvedParameters) -> dict[str, Any]:
    data: dict[str, Any] = {
        "method": str(parameters.method),
        "layer_thickness": _number(parameters.layer_thickness, "parameters.layer_thickness"),
        "build_direction": [
            _number(c, "parameters.build_direction") for c in parameters.build_direction
        ],
        "column_radius": _number(parameters.column_radius, "parameters.column_radius"),
        "cluster_distance": _number(parameters.cluster_distance, "parameters.cluster_distance"),
        "neighbors": int(parameters.neighbors),
        "stop_distance": _number(parameters.stop_distance, "parameters.stop_distance"),
        "point_spacing": _number(parameters.point_spacing, "parameters.point_spacing"),
    }
    for field in dataclasses.fields(parameters):  # fields added after DESIGN §4, after its keys
        if field.name not in data:
            data[field.name] = _plain(getattr(parameters, field.name), f"parameters.{field.name}")
    return data


def _plain(value: Any, where: str) -> Any:
    """A parameter value as JSON: None, bool, int, str, finite float, or a list of them."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return _number(float(value), where)
    if isinstance(value, tuple | list):
        return [_plain(item, where) for item in value]
    raise TypeError(f"{where}: cannot write a {type(value).__name__} as JSON")


def _rings(layer: Layer, where: str) -> list[NDArray[np.float64]]:
    """The layer's contour points as ``(m, 2)`` float64 arrays, checked finite."""
    rings = [np.asarray(c.points, dtype=np.float64).reshape(-1, 2) for c in layer.contours]
    if rings and not np.isfinite(np.concatenate(rings)).all():  # one check a layer
        bad = next(j for j, ring in enumerate(rings) if not np.isfinite(ring).all())
        raise ValueError(f"{where}.contours[{bad}].points holds non-finite coordinates")
    return rings


def _layer(layer: Layer, where: str) -> dict[str, Any]:
    rings = _rings(layer, where)
    return {
        "index": int(layer.index),
        "z": _number(layer.z, f"{where}.z"),
        "points": int(layer.points),
        "contours": [
            _contour(contour, ring, f"{where}.contours[{j}]")
            for j, (contour, ring) in enumerate(zip(layer.contours, rings, strict=True))
        ],
        "error": {"mean": _optional(layer.error.mean), "sum": _optional(layer.error.sum)},
        "quality": _quality(layer),
    }


def _quality(layer: Layer) -> dict[str, int]:
    return {"sections": int(layer.sections), "open_curves": int(layer.open_curves)}


def _contour(contour: Contour, ring: NDArray[np.float64], where: str) -> dict[str, Any]:
    data: dict[str, Any] = {
        "points": ring.tolist(),
        "closed": bool(contour.closed),
        "hole": bool(contour.hole),
        "area": _number(contour.area, f"{where}.area"),
        "class_points": int(contour.class_points),
    }
    if not contour.closed:
        data["reason"] = contour.reason
    return data


def _source(source: Mapping[str, Any]) -> dict[str, Any]:
    data = dict(source)
    for key in ("points", "dropped"):
        if key in data:
            data[key] = int(data[key])
    if "format" in data:
        data["format"] = str(data["format"])
    if "bounds" in data:
        bounds = np.asarray(data["bounds"], dtype=np.float64)
        if not np.isfinite(bounds).all():
            raise ValueError("source.bounds holds non-finite values")
        data["bounds"] = bounds.tolist()
    return data


def _number(value: float, where: str) -> float:
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{where} is not finite: {number}")
    return number


def _optional(value: float | None) -> float | None:
    if value is None:
        return None
    number = float(value)
    return number if math.isfinite(number) else None


# --- JSON text of the layers, written directly -----------------------------------------
#
# `result_to_json` writes each layer as ``_dumps(_layer(...))`` would, character for
# character, without building the dicts. Nearly all of its time is the coordinates' text:
# CPython's repr of a 17-digit float (David Gay's dtoa, what json.dumps calls) costs about
# 1 us, 0.35 s for the 272k coordinates of a 1M-point result. Above `_KERNEL_MIN_VALUES`
# coordinates they are written by a numba kernel instead, Ryu's shortest round trip
# (Ulf Adams, PLDI 2018) laid out as repr lays it out: the same text, about eight times faster.

_KERNEL_MIN_VALUES = 1 << 14  # below this, repr is quicker than loading the kernel
_BYTES_PER_VERTEX = 54  # "[" x ", " y "], ": a double takes at most 24 characters
_BOOL = {True: "true", False: "false"}


def _layer_texts(layers: Sequence[Layer]) -> list[str]:
    """``_dumps(_layer(layer, ...))`` of every layer, errors raised in the same order."""
    rings: list[NDArray[np.float64]] = []
    heads: list[str] = []  # each layer's text up to its contours
    tails: list[list[str]] = []  # each contour's text after its points
    ends: list[str] = []  # each layer's text after its contours
    for i, layer in enumerate(layers):
        where = f"layers[{i}]"
        layer_rings = _rings(layer, where)
        heads.append(
            f'{{"index": {int(layer.index)}, "z": {_number(layer.z, f"{where}.z")!r}, '
            f'"points": {int(layer.points)}, "contours": ['
        )
        tails.append(
            [
                _contour_tail(contour, f"{where}.contours[{j}]")
                for j, contour in enumerate(layer.contours)
            ]
        )
        error = layer.error
        ends.append(
            f'], "error": {{"mean": {_optional_text(error.mean)}, '
            f'"sum": {_optional_text(error.sum)}}}, "quality": {_dumps(_quality(layer))}}}'
        )
        rings += layer_rings
    points = iter(_ring_texts(rings))
    return [
        head + ", ".join(f'{{"points": {next(points)}{tail}' for tail in contours) + end
        for head, contours, end in zip(heads, tails, ends, strict=True)
    ]


def _contour_tail(contour: Contour, where: str) -> str:
    """A contour's text after its points, as `_contour` and `_dumps` write it."""
    closed = bool(contour.closed)
    text = (
        f', "closed": {_BOOL[closed]}, "hole": {_BOOL[bool(contour.hole)]}, '
        f'"area": {_number(contour.area, f"{where}.area")!r}, '
        f'"class_points": {int(contour.class_points)}'
    )
    if not closed:
        text += f', "reason": {_dumps(contour.reason)}'
    return text + "}"


def _optional_text(value: float | None) -> str:
    number = _optional(value)
    return "null" if number is None else repr(number)


def _ring_texts(rings: list[NDArray[np.float64]]) -> list[str]:
    """``repr(ring.tolist())`` of each ``(m, 2)`` finite ring: its JSON text."""
    vertices = sum(len(ring) for ring in rings)
    if not rings or 2 * vertices < _KERNEL_MIN_VALUES:
        return [repr(ring.tolist()) for ring in rings]
    values = np.concatenate(rings)  # C-contiguous float64: x, y of each vertex in turn
    sizes = np.array([len(ring) for ring in rings], dtype=np.int64)
    out = np.empty(_BYTES_PER_VERTEX * vertices + 2 * len(rings), dtype=np.uint8)
    ends = np.empty(len(rings), dtype=np.int64)
    length = _kernel()(values.reshape(-1).view(np.uint64), sizes, out, ends, *_tables())
    text = out[:length].tobytes().decode("ascii")
    return [text[start:end] for start, end in itertools.pairwise([0, *ends.tolist()])]


@functools.cache
def _kernel() -> Callable[..., int]:
    """`_write_rings` compiled (and cached on disk): numba is imported only when needed."""
    from slicer_core._jit import njit

    kernel: Callable[..., int] = njit(cache=True, nogil=True)(_write_rings)
    return kernel


_POW5_INV_BITS = 125  # bits of Ryu's tables of 2^k / 5^q and 5^i / 2^k
_POW5_BITS = 125


@functools.cache
def _tables() -> tuple[NDArray[np.uint64], NDArray[np.uint64], NDArray[np.uint64]]:
    """Ryu's tables as (n, 2) uint64 (low, high 64 bits), and 5^0 .. 5^21.

    ``inverse[q]`` is ``2^(bits(5^q) - 1 + 125) // 5^q + 1``, ``power[i]`` is 5^i to its
    125 leading bits.
    """
    inverse = np.empty((342, 2), dtype=np.uint64)
    for q in range(len(inverse)):
        five = 5**q
        value = (1 << (five.bit_length() - 1 + _POW5_INV_BITS)) // five + 1
        inverse[q] = (value & _LOW64, value >> 64)
    power = np.empty((326, 2), dtype=np.uint64)
    for i in range(len(power)):
        five = 5**i
        shift = five.bit_length() - _POW5_BITS
        value = five >> shift if shift >= 0 else five << -shift
        power[i] = (value & _LOW64, value >> 64)
    fives = np.array([5**q for q in range(22)], dtype=np.uint64)
    return inverse, power, fives


_LOW64 = (1 << 64) - 1
# uint64 constants for the kernel: numba would turn uint64 mixed with int64 into float64
_U0 = np.uint64(0)
_U1 = np.uint64(1)
_U2 = np.uint64(2)
_U4 = np.uint64(4)
_U5 = np.uint64(5)
_U10 = np.uint64(10)
_U32 = np.uint64(32)
_U52 = np.uint64(52)
_U63 = np.uint64(63)
_U64 = np.uint64(64)
_LOW32 = np.uint64(0xFFFFFFFF)
_SIGN = np.uint64(1 << 63)
_FRACTION = np.uint64((1 << 52) - 1)
_HIDDEN = np.uint64(1 << 52)
_EXPONENT = np.uint64(0x7FF)
_DIGIT, _DOT, _MINUS, _PLUS, _E = 48, 46, 45, 43, 101  # "0", ".", "-", "+", "e"
_OPEN, _CLOSE, _COMMA, _SPACE = 91, 93, 44, 32  # "[", "]", ",", " "


def _write_rings(bits, sizes, out, ends, inverse, power, fives):  # type: ignore[no-untyped-def]
    """Numba kernel: each ring written as Python writes ``repr(ring.tolist())``.

    Parameters
    ----------
    bits : (2 n,) uint64
        The IEEE bits of the finite coordinates, ring after ring, x and y of each vertex.
    sizes : (rings,) int64
        Vertices of each ring.
    out : uint8
        At least ``54 n + 2 rings`` bytes; receives the ASCII text.
    ends : (rings,) int64
        Set to the offset in ``out`` where each ring's text ends.
    inverse, power, fives
        The tables of `_tables`.

    Returns
    -------
    int
        The number of bytes written.

    One function with no calls, so that numba compiles it only when first used. Each
    double goes through Ryu's ``d2d`` (the shortest decimal in the interval of values
    that round to it, the closest one when several, ties to even: the digits CPython's
    repr picks) and is then laid out as repr does: fixed notation for decimal exponents
    from -4 to 15 (``0.0001``, ``1e+16``), at least two exponent digits (``1e-05``).
    """
    pos = 0
    at = 0
    for ring in range(len(sizes)):
        out[pos] = _OPEN
        pos += 1
        for vertex in range(sizes[ring]):
            if vertex > 0:
                out[pos] = _COMMA
                out[pos + 1] = _SPACE
                pos += 2
            out[pos] = _OPEN
            pos += 1
            for axis in range(2):
                if axis == 1:
                    out[pos] = _COMMA
                    out[pos + 1] = _SPACE
                    pos += 2
                word = bits[at]
                at += 1
                if word & _SIGN:
                    out[pos] = _MINUS
                    pos += 1
                if word & ~_SIGN == _U0:  # 0.0 and -0.0
                    out[pos] = _DIGIT
                    out[pos + 1] = _DOT
                    out[pos + 2] = _DIGIT
                    pos += 3
                    continue

                # Ryu, step 1: the double is m2 * 2^e2 (two extra bits for the bounds)
                fraction = word & _FRACTION
                biased = np.int64((word >> _U52) & _EXPONENT)
                # 1023 the bias, 52 the fraction bits, 2 the extra bits; subnormals as biased 1
                e2 = biased - 1077 if biased > 0 else biased - 1076
                m2 = fraction if biased == 0 else fraction | _HIDDEN
                accept_bounds = (m2 & _U1) == _U0
                mv = _U4 * m2
                mm_shift = _U1 if (fraction != _U0 or biased <= 1) else _U0

                # step 2: the value and its bounds (mv + 2, mv - 1 - mm_shift) times a
                # power of ten, exactly enough bits of it: vr, vp, vm
                vm_zeros = False
                vr_zeros = False
                if e2 >= 0:
                    q = ((e2 * 78913) >> 18) - (1 if e2 > 3 else 0)  # log10(2^e2) - 1
                    e10 = q
                    shift = _POW5_INV_BITS + ((q * 1217359) >> 19) + 1 - 1 - e2 + q
                    low = inverse[q, 0]
                    high = inverse[q, 1]
                else:
                    q = ((-e2 * 732923) >> 20) - (1 if -e2 > 1 else 0)  # log10(5^-e2) - 1
                    e10 = q + e2
                    i = -e2 - q
                    shift = q - (((i * 1217359) >> 19) + 1 - _POW5_BITS)
                    low = power[i, 0]
                    high = power[i, 1]
                vr = _U0
                vp = _U0
                vm = _U0
                for which in range(3):
                    m = mv if which == 0 else (mv + _U2 if which == 1 else mv - _U1 - mm_shift)
                    # (m * (high * 2^64 + low)) >> shift, 64 < shift < 128, with 32-bit halves
                    m_low = m & _LOW32
                    m_high = m >> _U32
                    b00 = m_low * (low & _LOW32)
                    b01 = m_low * (low >> _U32)
                    b10 = m_high * (low & _LOW32)
                    b11 = m_high * (low >> _U32)
                    mid1 = b10 + (b00 >> _U32)
                    mid2 = b01 + (mid1 & _LOW32)
                    top0 = b11 + (mid1 >> _U32) + (mid2 >> _U32)  # (m * low) >> 64
                    b00 = m_low * (high & _LOW32)
                    b01 = m_low * (high >> _U32)
                    b10 = m_high * (high & _LOW32)
                    b11 = m_high * (high >> _U32)
                    mid1 = b10 + (b00 >> _U32)
                    mid2 = b01 + (mid1 & _LOW32)
                    top2 = b11 + (mid1 >> _U32) + (mid2 >> _U32)
                    sum_low = ((mid2 << _U32) | (b00 & _LOW32)) + top0
                    if sum_low < top0:
                        top2 += _U1
                    dist = np.uint64(shift - 64)
                    value = (top2 << (_U64 - dist)) | (sum_low >> dist)
                    if which == 0:
                        vr = value
                    elif which == 1:
                        vp = value
                    else:
                        vm = value
                if e2 >= 0:
                    if q <= 21:  # are the dropped digits of vr or vm all zeros?
                        if mv % _U5 == _U0:
                            vr_zeros = mv % fives[q] == _U0
                        elif accept_bounds:
                            vm_zeros = (mv - _U1 - mm_shift) % fives[q] == _U0
                        elif (mv + _U2) % fives[q] == _U0:
                            vp -= _U1
                elif q <= 1:
                    vr_zeros = True
                    if accept_bounds:
                        vm_zeros = mm_shift == _U1
                    else:
                        vp -= _U1
                elif q < 63:
                    vr_zeros = (mv & ((_U1 << np.uint64(q)) - _U1)) == _U0

                # step 3: drop digits while vp and vm still differ in the digits kept
                removed = 0
                if vm_zeros or vr_zeros:  # rare: exact ties are possible
                    last = _U0
                    while vp // _U10 > vm // _U10:
                        vm_zeros = vm_zeros and vm % _U10 == _U0
                        vr_zeros = vr_zeros and last == _U0
                        last = vr % _U10
                        vr //= _U10
                        vp //= _U10
                        vm //= _U10
                        removed += 1
                    if vm_zeros:
                        while vm % _U10 == _U0:
                            vr_zeros = vr_zeros and last == _U0
                            last = vr % _U10
                            vr //= _U10
                            vp //= _U10
                            vm //= _U10
                            removed += 1
                    if vr_zeros and last == _U5 and vr % _U2 == _U0:
                        last = _U4  # exactly half way: round to even
                    up = bool((vr == vm and (not accept_bounds or not vm_zeros)) or last >= _U5)
                else:
                    up = False
                    while vp // _U10 > vm // _U10:
                        up = bool(vr % _U10 >= _U5)
                        vr //= _U10
                        vp //= _U10
                        vm //= _U10
                        removed += 1
                    up = up or bool(vr == vm)
                digits = vr + (_U1 if up else _U0)
                exponent = e10 + removed
                while digits % _U10 == _U0:
                    digits //= _U10
                    exponent += 1

                # step 4: the layout of repr: 0.DIGITS * 10^point
                count = 1
                limit = _U10
                while count < 17 and digits >= limit:
                    count += 1
                    limit *= _U10
                point = exponent + count
                if -4 < point <= 16:
                    if point <= 0:  # 0.000DIGITS
                        out[pos] = _DIGIT
                        out[pos + 1] = _DOT
                        pos += 2
                        for _ in range(-point):
                            out[pos] = _DIGIT
                            pos += 1
                        end = pos + count
                        for place in range(end - 1, pos - 1, -1):
                            out[place] = _DIGIT + np.int64(digits % _U10)
                            digits //= _U10
                        pos = end
                    elif point >= count:  # DIGITS000.0
                        end = pos + count
                        for place in range(end - 1, pos - 1, -1):
                            out[place] = _DIGIT + np.int64(digits % _U10)
                            digits //= _U10
                        pos = end
                        for _ in range(point - count):
                            out[pos] = _DIGIT
                            pos += 1
                        out[pos] = _DOT
                        out[pos + 1] = _DIGIT
                        pos += 2
                    else:  # DIG.ITS
                        end = pos + count + 1
                        place = end - 1
                        for n in range(count):
                            if n == count - point:
                                out[place] = _DOT
                                place -= 1
                            out[place] = _DIGIT + np.int64(digits % _U10)
                            digits //= _U10
                            place -= 1
                        pos = end
                    continue
                # D.IGITSe+XX, or De+XX
                if count > 1:
                    end = pos + count + 1
                    for place in range(end - 1, pos + 1, -1):
                        out[place] = _DIGIT + np.int64(digits % _U10)
                        digits //= _U10
                    out[pos + 1] = _DOT
                else:
                    end = pos + 1
                out[pos] = _DIGIT + np.int64(digits)
                pos = end
                power10 = point - 1
                out[pos] = _E
                out[pos + 1] = _PLUS if power10 >= 0 else _MINUS
                power10 = abs(power10)
                pos += 2
                if power10 >= 100:
                    out[pos] = _DIGIT + power10 // 100
                    pos += 1
                out[pos] = _DIGIT + (power10 // 10) % 10
                out[pos + 1] = _DIGIT + power10 % 10
                pos += 2
            out[pos] = _CLOSE
            pos += 1
        out[pos] = _CLOSE
        pos += 1
        ends[ring] = pos
    return pos
