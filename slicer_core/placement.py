"""Units and placement: the one transform from the input's numbers to millimetres on the bed."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from slicer_core.layers import rotation_to_z
from slicer_core.parameters import UNITS, ResolvedParameters

MILLIMETRES_PER_UNIT: dict[str, float] = {
    "mm": 1.0,
    "cm": 10.0,
    "m": 1000.0,
    "in": 25.4,
    "um": 1e-3,
}
"""What one input unit is in millimetres, for every value ``units`` accepts."""
assert tuple(MILLIMETRES_PER_UNIT) == UNITS, "one factor per unit of SliceParameters"

# A part whose largest extent (in mm) is outside [SMALLEST_MM, LARGEST_MM] gets a
# warning: smaller than a grain of sand, or larger than any build volume.
SMALLEST_MM = 1.0
LARGEST_MM = 2000.0
# Up to this size a part too large to print may be a scan of a real thing in its own
# units (a room, a vehicle, a terrain tile: lidar-simple.las is 4.6e3 US feet across,
# gymball.xyz 4.4 m), and no other unit is likelier: the warning names none. Above
# it, the numbers are taken for a smaller unit than the one given (a part in mm read
# as metres is 1000 times its size).
REAL_THING_MM = 20_000.0
# A named unit brings the part nearest to this size, within [SMALLEST_MM, LARGEST_MM].
PLAUSIBLE_MM = 100.0
# The units a too-large part's numbers may be in instead: those of drawings and part
# files. Micrometres are never suggested for a large part: a 4.6 m terrain tile read
# as 4.6 mm is no likelier than the tile itself.
PART_UNITS = ("mm", "cm", "in")


@dataclass(frozen=True)
class Placement:
    """How input coordinates become output coordinates (millimetres, build direction +z).

    ``output = factor * (input @ rotation.T) + offset``; the inverse maps any output
    coordinate (a contour point ``(x, y)`` at layer height ``z``) back to the input.

    Attributes
    ----------
    units : str
        What the input's numbers are (one of `UNITS`).
    scale : float
        The user's extra factor (> 0).
    z_origin : {"bed", "source"}
        ``bed``: the lowest point along the build direction is at height 0.
    rotation : (3, 3) float64
        The build direction onto +z (see ``slicer_core.layers.rotation_to_z``).
    factor : float
        Millimetres per input number: ``MILLIMETRES_PER_UNIT[units] * scale``.
    offset : (3,) float64
        Added after rotating and scaling: ``(0, 0, -lowest)`` on the bed, zeros otherwise.
    """

    units: str
    scale: float
    z_origin: str
    rotation: NDArray[np.float64]
    factor: float
    offset: NDArray[np.float64]

    @property
    def matrix(self) -> NDArray[np.float64]:
        """``(4, 4)`` homogeneous matrix: ``output = matrix @ (x, y, z, 1)``."""
        matrix = np.eye(4)
        matrix[:3, :3] = self.factor * self.rotation
        matrix[:3, 3] = self.offset
        return matrix + 0.0  # no -0.0

    @property
    def inverse(self) -> NDArray[np.float64]:
        """``(4, 4)`` homogeneous matrix: ``input = inverse @ (x, y, z, 1)`` of an output point."""
        inverse = np.eye(4)
        inverse[:3, :3] = self.rotation.T / self.factor
        inverse[:3, 3] = -(self.rotation.T @ self.offset) / self.factor
        return inverse + 0.0

    @classmethod
    def of(cls, parameters: ResolvedParameters) -> Placement:
        """The placement a slice used, from the parameters it reports."""
        factor = MILLIMETRES_PER_UNIT[parameters.units] * parameters.scale
        rotation = rotation_to_z(parameters.build_direction)
        offset = np.array([0.0, 0.0, parameters.z_offset])
        return cls(
            parameters.units, parameters.scale, parameters.z_origin, rotation, factor, offset
        )

    def apply(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Input points ``(n, 3)`` as output points ``(n, 3)`` (``points`` if nothing moves)."""
        placed = points
        if not np.array_equal(self.rotation, np.eye(3)):
            placed = placed @ self.rotation.T
        if self.factor != 1.0:
            placed = placed * self.factor
        if self.offset.any():
            placed = placed + self.offset
        return placed


def place(
    points: NDArray[np.float64],
    *,
    units: str,
    scale: float,
    z_origin: str,
    build_direction: tuple[float, float, float],
) -> tuple[Placement, NDArray[np.float64]]:
    """Place a part whose vertices or points are ``points`` ``(n, 3)``, n >= 1.

    Returns
    -------
    placement : Placement
    placed : (n, 3) float64
        ``placement.apply(points)``; on the bed its lowest height is exactly 0.
    """
    rotation = rotation_to_z(build_direction)
    factor = MILLIMETRES_PER_UNIT[units] * scale
    placement = Placement(units, float(scale), z_origin, rotation, factor, np.zeros(3))
    placed = placement.apply(points)
    if z_origin == "bed":
        offset = np.array([0.0, 0.0, -float(placed[:, 2].min())])
        placement = Placement(units, float(scale), z_origin, rotation, factor, offset)
        placed = placed + offset if placed is not points else placement.apply(points)
    return placement, placed


def unit_warning(extent: NDArray[np.float64], units: str) -> str | None:
    """A warning when the part's size in mm is not printable, naming a likelier unit if any.

    A part under ``SMALLEST_MM`` is taken to be in a larger unit than ``units`` (the
    larger unit that brings it nearest to ``PLAUSIBLE_MM``); one over
    ``REAL_THING_MM`` in a smaller one of ``PART_UNITS``. A unit is named only where
    it makes the part printable; between ``LARGEST_MM`` and ``REAL_THING_MM`` (a
    scan of a room or of terrain in its own units) the warning asks for ``--scale``.

    Parameters
    ----------
    extent : (3,) float64
        The part's size along x, y and the build direction, in millimetres.
    units : str
        The units the input was read in.
    """
    largest = float(np.max(extent))
    if not math.isfinite(largest) or largest <= 0 or SMALLEST_MM <= largest <= LARGEST_MM:
        return None
    current = MILLIMETRES_PER_UNIT[units]
    size = f"the part is {float(extent[2]):.3g} mm tall and {largest:.3g} mm across"
    if LARGEST_MM < largest <= REAL_THING_MM:
        return f"{size}, larger than any build volume: shrink it with --scale, or check --units"

    def in_mm(unit: str) -> float:
        return largest * MILLIMETRES_PER_UNIT[unit] / current

    if largest < SMALLEST_MM:
        candidates = [unit for unit in UNITS if MILLIMETRES_PER_UNIT[unit] > current]
    else:
        candidates = [unit for unit in PART_UNITS if MILLIMETRES_PER_UNIT[unit] < current]
    printable = [unit for unit in candidates if SMALLEST_MM <= in_mm(unit) <= LARGEST_MM]
    if not printable:
        return f"{size}: check --units and --scale"
    best = min(printable, key=lambda unit: abs(math.log10(in_mm(unit) / PLAUSIBLE_MM)))
    return f"{size}: did you mean `--units {best}`?"
