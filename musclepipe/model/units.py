"""Parameter values a person can type: ``30mm``, ``0.03 m``, ``3cm``, ``1.5 kN/m``.

A parameter's value is a bare number in its own unit (``musclepipe params``: SI inside the code),
or a number with a unit, converted to the parameter's unit by pint.  The conversion happens once,
where the text arrives (``--set``, sweep configs and their overrides, ``simulate(overrides=...)``
through :func:`musclepipe.model.parameters.resolve`), so ``pe_rest_length=30mm`` and ``=0.03`` are
the same run (the same run id in a sweep).

Why pint rather than a table of our own: the parameters carry eight kinds of unit (m, kg, s, g,
N/m, N*s/m, N/g, Hz/mm) and a person types many spellings of each (``mm``, ``um``, ``µm``,
``N/mm``, ``kN/m``, ``N s/m``, ``ms``); pint parses all of them, knows their dimensions (so ``30 N``
for a length is refused by name) and is well kept.  Its cost, importing it and building the registry
is paid only by a value that has a unit: a bare number never imports it, so
``musclepipe --help`` and every unit-less run never pay for it.

A bare number outside its parameter's plausible range (:attr:`Parameter.plausible
<musclepipe.model.parameters.Parameter.plausible>`: a length over 1 m, a stiffness below 1 N/m)
is most likely typed in another unit (``pe_rest_length=30`` meant mm): :func:`implausible` says so
in one line, which the entry points give as an :class:`ImplausibleValue` warning (an error with
``--strict``); a value typed with a unit is checked against the same range (``3 furlongs``).
"""

from __future__ import annotations

import functools
import math
import re

from musclepipe.errors import InputError

#: A number with nothing after it (what ``float`` reads, without pint)
_BARE = re.compile(r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*$")
#: what a value with a unit starts with: its number
_LEADING_NUMBER = re.compile(r"[+-]?(\d|\.\d)")


class ImplausibleValue(UserWarning, InputError):
    """A bare number far outside its parameter's plausible range (probably another unit).

    A warning by default; with ``warnings.simplefilter("error", ImplausibleValue)`` (the CLI's
    ``--strict``) it is raised, and being an :class:`InputError` it reads as one line."""


@functools.cache
def _registry():
    import pint  # lazily: its import and registry are paid only by a value that has a unit

    return pint.UnitRegistry(autoconvert_offset_to_baseunit=False)


def has_unit(raw: object) -> bool:
    """Whether ``raw`` is text with something after its number (``'30mm'``; ``'30'`` is bare)."""
    return isinstance(raw, str) and not _BARE.match(raw) and raw.strip().lower() not in ("nan", "inf", "-inf", "+inf")


def convert(label: str, raw: str, unit: str) -> float:
    """The number in ``unit`` of the text ``raw`` (``'30mm'`` -> 0.03 for unit ``'m'``), or one
    :class:`InputError` line naming ``label``, what was typed and the unit it must convert to."""
    import pint

    text = raw.strip().replace("µ", "u").replace("·", "*")
    if not _LEADING_NUMBER.match(text):  # "mm" alone would be pint's 1 mm
        raise InputError(f"{label}{raw!r} is not a number with a unit (e.g. 30mm, 0.03 m; this parameter is in {unit})")
    ureg = _registry()
    try:
        target = ureg.Unit("dimensionless" if unit == "1" else unit)
    except (pint.PintError, ValueError, TypeError, AttributeError, SyntaxError):
        raise InputError(f"{label}{raw!r}: this parameter takes a bare number in {unit} (no unit to convert)") from None
    try:
        q = ureg.Quantity(text)
    except (pint.PintError, ValueError, TypeError, AttributeError, SyntaxError, KeyError, ZeroDivisionError):
        raise InputError(f"{label}{raw!r} is not a number with a unit (e.g. 30mm, 0.03 m; this parameter is in {unit})") from None
    if not isinstance(q, ureg.Quantity) or not math.isfinite(float(getattr(q, "magnitude", math.nan))):
        raise InputError(f"{label}{raw!r} is not a number with a unit (this parameter is in {unit})")
    try:
        return float(q.to(target).magnitude)
    except pint.DimensionalityError:
        raise InputError(f"{label}{raw!r}: {q.units:~} does not convert to {unit}, this parameter's unit") from None


def implausible(name: str, value: float, unit: str, plausible: tuple[float, float] | None,
                typed: str | None = None) -> str | None:
    """One line saying why ``value`` (in ``unit``; ``typed``: the text with a unit it came from,
    None for a bare number) is implausible for ``name``, or None.  Zero is always plausible for
    a parameter that may be zero: it switches the element off."""
    if plausible is None or value == 0 or not math.isfinite(value):
        return None
    lo, hi = plausible
    if lo <= value <= hi:
        return None
    span = f"outside its plausible range {lo:g}-{hi:g} {unit}"
    if typed is not None:
        return f"{name}={typed} is {value:g} {unit}, {span}"
    return (f"{name}={value:g} is read as {value:g} {unit}, {span}; "
            f"if another unit was meant, type it (e.g. {name}={value:g}{_hint(unit)})")


def _hint(unit: str) -> str:
    return {"m": "mm", "kg": "g", "s": "ms", "N/m": "N/mm", "N*s/m": "N*s/mm"}.get(unit, unit)
