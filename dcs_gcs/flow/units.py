"""Units of flow files: CF/UDUNITS strings to metres, seconds and m/s, through pint.

The registry is cf_xarray's pint registry, which reads UDUNITS spellings (``m s-1``,
``meter second-1``, ``cm/s``, ``km``, ``knots``, ``hours``, ``degrees_east``). A variable
whose ``units`` attribute is missing, or not a length / time / speed, is refused with a
message naming the variable and the spec key that says what it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from dcs_gcs.errors import FlowDataError, shown

#: What each kind of quantity converts to, and the spec key that overrides a file's units.
KINDS = {
    "length": ("m", "[length]", "length_units", "km"),
    "time": ("s", "[time]", "time_units", "hours"),
    "velocity": ("m/s", "[length] / [time]", "velocity_units", "m s-1"),
}

#: The units string of dimensionless (domain) values, CF's "1".
DIMENSIONLESS = "1"


@dataclass(frozen=True)
class Conversion:
    """A variable's units and the factor that takes its values to SI (1.0 for ``"1"``)."""

    variable: str
    units: str
    factor: float
    given: bool  #: True when the units came from the spec, not from the file

    @property
    def dimensionless(self) -> bool:
        return self.units.strip() == DIMENSIONLESS

    def describe(self) -> str:
        source = "spec" if self.given else "file"
        return f"{self.variable} [{self.units}] x {self.factor:g} ({source})"


def registry():
    """cf_xarray's pint registry (UDUNITS spellings)."""
    from cf_xarray.units import units

    return units


def conversion(
    variable: str, attrs_units: str | None, kind: str, where: str, override: str = ""
) -> Conversion:
    """How to take ``variable``'s values to SI: a factor from its ``units`` (or ``override``).

    Raises :class:`FlowDataError` naming ``where``, the variable and the spec key when the
    units are missing, unreadable or of the wrong dimension.
    """
    target, dimension, key, example = KINDS[kind]
    given = bool(override)
    hint = f'set [flow] {key} (e.g. {key} = "{example}")'
    if not given and attrs_units is not None and not isinstance(attrs_units, str):
        raise FlowDataError(
            f"{where}: '{variable}' has units {shown(attrs_units)}, not text; {hint}"
        )
    text = (override or attrs_units or "").strip()
    if not text:
        raise FlowDataError(f"{where}: '{variable}' has no units attribute; {hint}")
    if text == DIMENSIONLESS:
        return Conversion(variable, text, 1.0, given)
    ureg = registry()
    try:
        quantity = ureg.Quantity(1.0, text)
        same = quantity.dimensionality == ureg.Quantity(1.0, target).dimensionality
        factor = float(quantity.to(target).magnitude) if same else 1.0
    except Exception:  # pint's parser raises many types (and tokenize's) for odd text
        raise FlowDataError(
            f"{where}: '{variable}' has units {shown(text)}, which are not known; {hint}"
        ) from None
    if not same:
        source = "[flow] " + key if given else "its units attribute"
        raise FlowDataError(
            f"{where}: '{variable}' has units {shown(text)} ({source}), not a {kind} "
            f"{dimension}; {hint}"
        )
    if not 0 < abs(factor) < math.inf:
        raise FlowDataError(
            f"{where}: '{variable}' has units {shown(text)}, a factor of {factor:g}"
        )
    return Conversion(variable, text, factor, given)


def is_degrees(units: str | None) -> bool:
    """True for CF's spellings of degrees of longitude or latitude."""
    text = (units if isinstance(units, str) else "").strip().lower()
    return text.startswith("degree") and not text.startswith("degree_c")
