"""Units of FMU variables and SSP connectors, and the linear conversion between two of them.

A unit is its SI base-unit exponents with a factor and an offset, as FMI 2.0 / 3.0's `<BaseUnit>` and SSP's
`<ssc:BaseUnit>` give it: value in base units = factor x value + offset. An FMU or SSP that declares its
units so is read from its own declaration; a unit named without one (FMI 1.0 has none; many FMUs name a
unit and no more) is looked up by its name in `NAMED`, the usual ones of ship models. A name not there is
unknown: its conversion cannot be checked, and is then the user's to give.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Unit:
    name: str
    exponents: tuple[int, ...]  # in BASE's order
    factor: float = 1.0
    offset: float = 0.0

    def same_dimension(self, other: Unit) -> bool:
        return self.exponents == other.exponents


def unit(name: str, factor: float = 1.0, offset: float = 0.0, **exponents: int) -> Unit:
    return Unit(name, tuple(int(exponents.get(b, 0)) for b in BASE), float(factor), float(offset))


KNOT = 1852.0 / 3600.0
DEG = math.pi / 180.0
#: Units by name, for those declared without a base unit. Shaft speed is a frequency (rad is left out of rpm,
#: as the built-in FMUs declare it: 1 rpm = 1/60 s^-1).
NAMED: dict[str, Unit] = {u.name: u for u in (
    unit("1"), unit("-"), unit(""), unit("%", 0.01),
    unit("m", m=1), unit("km", 1000.0, m=1), unit("nmi", 1852.0, m=1), unit("NM", 1852.0, m=1),
    unit("ft", 0.3048, m=1),
    unit("rad", rad=1), unit("deg", DEG, rad=1), unit("degree", DEG, rad=1), unit("°", DEG, rad=1),
    unit("m/s", m=1, s=-1), unit("km/h", 1000.0 / 3600.0, m=1, s=-1), unit("kn", KNOT, m=1, s=-1),
    unit("knot", KNOT, m=1, s=-1), unit("knots", KNOT, m=1, s=-1), unit("kt", KNOT, m=1, s=-1),
    unit("rad/s", rad=1, s=-1), unit("deg/s", DEG, rad=1, s=-1), unit("1/s", s=-1), unit("Hz", s=-1),
    unit("rpm", 1.0 / 60.0, s=-1), unit("1/min", 1.0 / 60.0, s=-1), unit("rev/min", 1.0 / 60.0, s=-1),
    unit("N", kg=1, m=1, s=-2), unit("kN", 1000.0, kg=1, m=1, s=-2), unit("N.m", kg=1, m=2, s=-2),
    unit("Nm", kg=1, m=2, s=-2), unit("kN.m", 1000.0, kg=1, m=2, s=-2), unit("s", s=1),
)}


class ConversionError(ValueError):
    """Two units of different dimensions, or an explicit conversion that contradicts the declared units."""


def conversion(bus: Unit, plant: Unit) -> tuple[float, float]:
    """(scale, offset) with plant value = scale x bus value + offset, for a quantity in `bus` on the bus and
    in `plant` in the plant."""
    if not bus.same_dimension(plant):
        raise ConversionError(f"{plant.name or 'dimensionless'} is not a unit of {bus.name or 'a pure number'}")
    # base = f_b * bus + o_b = f_p * plant + o_p
    scale = bus.factor / plant.factor
    offset = (bus.offset - plant.offset) / plant.factor
    return scale, offset


def agrees(given: tuple[float, float], derived: tuple[float, float]) -> bool:
    """An explicit (scale, offset) is the one the units give (to 1e-9, relative)."""
    return all(math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) for a, b in zip(given, derived, strict=True))
