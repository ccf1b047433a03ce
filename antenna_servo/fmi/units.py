"""Units as SSP/FMI define them: SI base-unit exponents, a factor and an offset.

A value v in unit u is v*u.factor + u.offset in the SI base units (with 'rad'
counted as a base unit, as FMI and SSP do).  Two units are compatible when
their exponents agree; equal when exponents, factor and offset agree (so
'deg/s' from one file and 'deg/s' from another are equal even if both were
spelled out independently).
"""
import math
from dataclasses import dataclass, field

BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Unit:
    name: str
    exponents: tuple = (0,) * len(BASE)   # in BASE order
    factor: float = 1.0
    offset: float = 0.0

    def compatible(self, other):
        return self.exponents == other.exponents

    def same(self, other):
        return (self.compatible(other) and math.isclose(self.factor, other.factor, rel_tol=1e-12)
                and math.isclose(self.offset, other.offset, rel_tol=1e-12, abs_tol=1e-15))

    def convert(self, value, target):
        """`value` in this unit expressed in unit `target` (must be compatible)."""
        return ((value * self.factor + self.offset) - target.offset) / target.factor

    def describe(self):
        dims = " ".join(f"{b}^{e}" for b, e in zip(BASE, self.exponents) if e)
        return f"{self.name} (= {self.factor:g} {dims or '1'}{' + offset' if self.offset else ''})"


#: Typographic spellings of unit names and the ASCII the FMUs and SSP files use
#: ('in³/s' is 'in3/s', 'ft·lbf' is 'ft.lbf', '°/s' is 'deg/s', 'ft*lbf' is 'ft.lbf').
_SPELLINGS = str.maketrans({"³": "3", "²": "2", "^": "", "·": ".", "⋅": ".", "•": ".", "*": ".",
                            "°": "deg", "µ": "u", "μ": "u", "Ω": "Ohm"})


def ascii_name(name):
    """A unit name as the FMUs spell it: every host reads user-written units through this."""
    return name.strip().translate(_SPELLINGS)


def make_unit(name, factor=1.0, offset=0.0, **exps):
    return Unit(name, tuple(int(exps.get(b, 0)) for b in BASE), float(factor), float(offset))


def from_base_unit_attrs(name, attrs):
    """A Unit from the attributes of an SSP/FMI <BaseUnit> element."""
    return make_unit(name, float(attrs.get("factor", 1.0)), float(attrs.get("offset", 0.0)),
                     **{b: int(attrs[b]) for b in BASE if b in attrs})


_DEG = math.pi / 180.0

#: Units a user may write on stimulus values without defining them (a caller of `load` may
#: define more, e.g. the servo's encoder count: see stimuli.py).
KNOWN = {u.name: u for u in (
    make_unit("1"),
    make_unit("rad", rad=1), make_unit("deg", _DEG, rad=1), make_unit("mdeg", _DEG / 1000, rad=1),
    make_unit("arcsec", _DEG / 3600, rad=1), make_unit("mrad", 1e-3, rad=1),
    make_unit("urad", 1e-6, rad=1),
    make_unit("rad/s", rad=1, s=-1), make_unit("deg/s", _DEG, rad=1, s=-1),
    make_unit("mdeg/s", _DEG / 1000, rad=1, s=-1),
    make_unit("s", s=1), make_unit("ms", 1e-3, s=1),
    make_unit("N.m", kg=1, m=2, s=-2), make_unit("ft.lbf", 1.3558179483314004, kg=1, m=2, s=-2),
    make_unit("psi", 6894.757293168361, kg=1, m=-1, s=-2),
    make_unit("V", kg=1, m=2, s=-3, A=-1), make_unit("mA", 1e-3, A=1),
)}


@dataclass
class UnitTable:
    """Unit definitions by name, merged from the SSD, SSV and FMU files."""
    units: dict = field(default_factory=dict)

    def add(self, unit, where):
        old = self.units.get(unit.name)
        if old is not None and not old.same(unit):
            from .errors import MismatchError
            raise MismatchError(f"{where}: unit '{unit.name}' is defined as {unit.describe()} but "
                                f"elsewhere as {old.describe()}")
        self.units.setdefault(unit.name, unit)

    def get(self, name):
        return self.units.get(name) or KNOWN.get(name)
