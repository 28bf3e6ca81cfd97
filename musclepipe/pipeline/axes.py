"""The axes of a sweep: which keys they are, what values each may hold, and ranges.

**Ranges** mean one thing wherever they are written, in a config or in an override:

* ``{start, stop, step}`` (a TOML table, an override dict ``{start:0,stop:5,step:0.5}``, or
  Hydra's ``range(0, 5, 0.5)``) is Python's ``range`` / ``numpy.arange``: **the stop is
  excluded**, floats allowed.  ``{start = 0, stop = 20, step = 0.1}`` is 0, 0.1, ..., 19.9.
* ``{start, stop, num}`` is ``numpy.linspace``: ``num`` values, **both ends included**
  (``{start = 0, stop = 7.77, num = 21}``: the quick-release loads up to Table 5.5's 7.77 N).

Values are ``start + i*step`` rounded to 12 significant digits, so 0.1-steps give 0.3, not
0.30000000000000004, and a stop within 1e-9 steps of a grid point counts as reached (so it is
excluded).  Integer ``start`` and ``step`` give integers.
"""

from __future__ import annotations

import difflib
import math
import warnings

from musclepipe.errors import InputError
from musclepipe.model.catalogue import End, get_model
from musclepipe.model.parameters import BY_NAME, check_number, implausible, resolve
from musclepipe.model.protocols import ReflexPhase
from musclepipe.model.units import ImplausibleValue, has_unit
from musclepipe.model.relations import check_frequency
from musclepipe.pipeline.errors import ConfigError

#: keys of [sweep] that are axes (also allowed in [[sweep.grid]]), in expansion order
AXES = ("models", "frequencies", "loads", "duration", "twitch", "end", "reflex_phase", "substeps")
SWEEP_KEYS = ("name", "description", "set", "output", "grid", "release_time", "relations", "excitation") + AXES
GRID_KEYS = ("label", "set", "release_time", "excitation") + AXES
OUTPUT_KEYS = ("traces", "every", "precision", "columns", "energy")
#: keys that, overridden, *select* among the values of a grid that sets them (see config)
SELECT_KEYS = ("models", "frequencies")
#: most values one range may give
MAX_RANGE = 1_000_000

_ENDS = {"fixed": End.FIXED, "free": End.FREE, "held-then-free": End.HELD_THEN_FREE,
         "held_then_free": End.HELD_THEN_FREE}
_PHASES = {"product": ReflexPhase.PRODUCT, "integrated": ReflexPhase.INTEGRATED}


def suggest(word: str, choices) -> str:
    close = difflib.get_close_matches(word, list(choices), n=2, cutoff=0.6)
    return f"; did you mean {' or '.join(close)}?" if close else ""


def type_name(v) -> str:
    return {bool: "boolean", int: "integer", float: "number", str: "string", list: "list",
            dict: "table"}.get(type(v), type(v).__name__)


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _tidy(x: float) -> float:
    return float(f"{x:.12g}") + 0.0


def _finite(loc: str, **numbers) -> None:
    for k, v in numbers.items():
        if not is_number(v):
            raise ConfigError(f"{loc}.{k}: expected a number, got {type_name(v)} {v!r}")
        if not math.isfinite(v):
            raise ConfigError(f"{loc}.{k} = {v!r} is not a finite number")


def arange(loc: str, start, stop, step) -> list:
    """``start, start+step, ...`` while before ``stop`` (stop excluded), as described above."""
    _finite(loc, start=start, stop=stop, step=step)
    if step == 0:
        raise ConfigError(f"{loc}.step must not be 0")
    n = max(0, math.ceil((stop - start) / step - 1e-9))
    if n > MAX_RANGE:
        raise ConfigError(f"{loc}: range from {start!r} to {stop!r} by {step!r} has {n} values (at most 1,000,000)")
    if n == 0:
        raise ConfigError(f"{loc}: range from {start!r} to {stop!r} by {step!r} is empty (the stop is excluded)")
    vals = [_tidy(start + i * step) for i in range(n)]
    return [int(v) for v in vals] if isinstance(start, int) and isinstance(step, int) else vals


def linspace(loc: str, start, stop, num, integer: bool) -> list:
    """``num`` values from ``start`` to ``stop``, both included."""
    _finite(loc, start=start, stop=stop, num=num)
    if not isinstance(num, int) or not 1 <= num <= MAX_RANGE:
        raise ConfigError(f"{loc}.num = {num!r} must be a whole number from 1 to 1,000,000")
    if num == 1:
        return [start]
    vals = [_tidy(start + (stop - start) * i / (num - 1)) for i in range(num)]
    return [int(v) for v in vals] if integer and all(v == int(v) for v in vals) else vals


def range_table(loc: str, t: dict, integer: bool) -> list:
    allowed = ("start", "stop", "step", "num")
    for k in t:
        if k not in allowed:
            raise ConfigError(f"{loc}: unknown key {k!r} in a range table (start, stop and step or num){suggest(k, allowed)}")
    for k in ("start", "stop"):
        if k not in t:
            raise ConfigError(f"{loc}: a range table needs {k!r} (start, stop and step or num)")
    if ("step" in t) == ("num" in t):
        raise ConfigError(f"{loc}: a range table needs exactly one of 'step' or 'num'")
    if "num" in t:
        return linspace(loc, t["start"], t["stop"], t["num"], integer)
    return arange(loc, t["start"], t["stop"], t["step"])


def values(loc: str, raw, integer: bool = False) -> list:
    """One value, a list, or a range table -> the list of values of an axis."""
    if isinstance(raw, dict):
        vals = range_table(loc, raw, integer)
    elif isinstance(raw, list):
        vals = raw
    else:
        vals = [raw]
    if not vals:
        raise ConfigError(f"{loc} is empty (an axis needs at least one value)")
    return vals


def axis(loc: str, raw, check, *, integer: bool = False) -> tuple:
    """The checked, canonical values of one axis; duplicates are an error."""
    vals = values(loc, raw, integer)
    out = []
    seen: dict = {}
    for i, v in enumerate(vals):
        vloc = f"{loc}[{i}]" if isinstance(raw, (list, dict)) else loc
        if isinstance(v, (list, dict)):
            raise ConfigError(f"{vloc}: expected a single value, got a {type_name(v)}")
        try:
            c = check(v)
        except InputError as exc:
            raise ConfigError(f"{vloc}: {exc}") from None
        if c in seen:
            raise ConfigError(f"{loc} has the value {v!r} twice (positions {seen[c]} and {i})")
        seen[c] = i
        out.append(c)
    return tuple(out)


# ----------------------------------------------------------------------------- value checks


def _number(label: str, unit: str, **kw):
    def check(v):
        if not is_number(v):
            raise InputError(f"expected a number ({unit}), got {type_name(v)} {v!r}")
        return check_number(label, v, unit, **kw) + 0.0
    return check


def _model(v):
    if not isinstance(v, int) or isinstance(v, bool):
        raise InputError(f"expected a model number 1-9, got {type_name(v)} {v!r}")
    return get_model(v).number


def _frequency(v):
    if not is_number(v):
        raise InputError(f"expected a frequency in Hz, got {type_name(v)} {v!r}")
    return check_frequency(v)


def _bool(v):
    if not isinstance(v, bool):
        raise InputError(f"expected true or false, got {type_name(v)} {v!r}")
    return v


def _choice(kind: str, table: dict):
    def check(v):
        if not isinstance(v, str) or v.lower() not in table:
            names = ", ".join(k for k in table if "_" not in k)
            got = f"{type_name(v)} {v!r}" if not isinstance(v, str) else repr(v)
            raise InputError(f"{kind} {got} is not one of {names}")
        return table[v.lower()].name.lower()
    return check


def _duration(v):
    if not is_number(v):
        raise InputError(f"expected a duration in s, got {type_name(v)} {v!r}")
    return check_number("duration", v, "s", positive=True) + 0.0


def _substeps(v):
    if not is_number(v):
        raise InputError(f"expected a whole number of RK4 steps, got {type_name(v)} {v!r}")
    return int(check_number("substeps", v, "RK4 steps per sample interval", positive=True, integer=True))


def param_check(name: str):
    """The check of one model parameter's values (``musclepipe params`` lists them): a number in
    the parameter's unit, or a string with a unit (``"30mm"``, :mod:`musclepipe.model.units`).
    A bare number outside the plausible range warns (:class:`~musclepipe.model.units.ImplausibleValue`)."""
    def check(v):
        if not (is_number(v) or has_unit(v)):
            raise InputError(f"expected a number ({BY_NAME[name].unit}) or one with a unit, got {type_name(v)} {v!r}")
        value = resolve({name: v})[name] + 0.0
        why = implausible(name, v)
        if why:
            warnings.warn(ImplausibleValue(why), stacklevel=2)
        return value
    return check


#: axis -> (check of one value, whether a range of it gives integers)
CHECKS = {
    "models": (_model, True),
    "frequencies": (_frequency, True),
    "loads": (_number("load", "N"), False),
    "duration": (_duration, False),
    "twitch": (_bool, False),
    "end": (_choice("end", _ENDS), False),
    "reflex_phase": (_choice("reflex_phase", _PHASES), False),
    "substeps": (_substeps, True),
}
