"""Physical units at the edge of the model: a small table of units per dimension.

The model is dimensionless (length in ``l_f``, time in ``tau_d``, stress in ``mu_eq``).  A
configuration may give a quantity as a string with a unit, ``"40 mm"`` or ``"0.5 MPa"``;
:func:`to_si` reads it, and :meth:`ngvpf.params.Physical.scale` turns the SI value into the
model's.  Results go the other way: ``value * scale(dimension)`` in the SI unit
:data:`SI_UNITS` names.
"""
from __future__ import annotations

import re

#: the units each dimension accepts, with their value in SI
DIMENSIONS: dict[str, dict[str, float]] = {
    "1": {"": 1.0},
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "nm": 1e-9},
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "min": 60.0, "h": 3600.0},
    "rate": {"1/s": 1.0, "/s": 1.0, "s^-1": 1.0, "1/ms": 1e3, "1/min": 1.0 / 60.0,
             "1/h": 1.0 / 3600.0},
    "speed": {"m/s": 1.0, "cm/s": 1e-2, "mm/s": 1e-3, "um/s": 1e-6, "mm/min": 1e-3 / 60.0,
              "m/min": 1.0 / 60.0},
    "stress": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "GPa": 1e9, "N/m^2": 1.0, "N/mm^2": 1e6},
    "energy_per_area": {"J/m^2": 1.0, "J/m2": 1.0, "N/m": 1.0, "kJ/m^2": 1e3, "mJ/m^2": 1e-3,
                        "kN/m": 1e3},
    "force_per_length": {"N/m": 1.0, "kN/m": 1e3, "N/mm": 1e3},
    "energy_per_length": {"J/m": 1.0, "N": 1.0},
    "power_per_length": {"W/m": 1.0},
}

#: the SI unit each dimension is reported in
SI_UNITS = {"1": "", "length": "m", "time": "s", "rate": "1/s", "speed": "m/s", "stress": "Pa",
            "energy_per_area": "J/m^2", "force_per_length": "N/m", "energy_per_length": "J/m",
            "power_per_length": "W/m"}

#: the model's unit of each dimension (for comments and help texts)
MODEL_UNITS = {"1": "-", "length": "l_f", "time": "tau_d", "rate": "1/tau_d",
               "speed": "l_f/tau_d", "stress": "mu_eq", "energy_per_area": "mu_eq l_f",
               "force_per_length": "mu_eq l_f", "energy_per_length": "mu_eq l_f^2",
               "power_per_length": "mu_eq l_f^2/tau_d"}

_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?inf)\s*(.*?)\s*$")


class UnitError(ValueError):
    """A quantity with a unit that its dimension does not accept, or no number at all."""


def to_si(text: str, dimension: str, key: str = "value") -> float:
    """The SI value of ``text`` (``"<number> <unit>"``) of ``dimension``; ``key`` names the
    configuration key in the error message."""
    if dimension not in DIMENSIONS:
        raise UnitError(f"{key}: unknown dimension {dimension!r}")
    m = _QUANTITY.match(str(text))
    units = DIMENSIONS[dimension]
    if not m:
        raise UnitError(f"{key} = {text!r} is not a number with a unit; e.g. "
                        f"'1.5 {next(iter(units))}' (units: {', '.join(units)})")
    number, unit = float(m.group(1)), m.group(2)
    if unit not in units:
        raise UnitError(f"{key} = {text!r}: {unit!r} is not a unit of {dimension}; allowed: "
                        f"{', '.join(u for u in units if u) or 'none (a plain number)'}")
    return number * units[unit]


def format_si(value: float, dimension: str) -> str:
    """``value`` (SI) as text with its SI unit, e.g. ``"0.0005 m/s"``."""
    unit = SI_UNITS[dimension]
    return f"{value:.6g} {unit}".strip()
