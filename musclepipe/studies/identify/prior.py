"""What the estimator assumes before it sees the data: which parameters are free, their nominal
values and bounds, the fixed ones, and the form of fv.

Default (no PRIORS.toml): ``se_stiffness``, ``pe_damping``, ``pe_stiffness``, ``muscle_mass`` and
``load_mass`` free within +-25 % of the thesis values (§4.3.1), every other parameter at the
thesis value, the fl table the thesis's (§4.3.2.3), fv as values at the thesis table's velocity
nodes (§4.3.2.2).  PRIORS.toml::

    [free.se_stiffness]          # a [free] table replaces the default free set
    nominal = 1500.0             # default: the thesis value (or [fixed]'s)
    low = 1200.0                 # default: nominal * (1 - relative)
    high = 1800.0
    relative = 0.25              # default half-width when low/high are not given
    [fixed]                      # parameters held at a value other than the thesis's
    pe_rest_length = 0.04
    [fv]
    form = "table"               # or "hill" (a Hill curve, an eccentric branch), "spline"; "nodes" = "table"
    velocity_cm_s = [-11, -5.5, 0, 5.5, 11, 22]   # the nodes (default: the thesis table's)
    knots_cm_s = [-5.5, 0, 2, 4, 8, 16.5]         # the spline's knots (default: cross-validated)
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

from musclepipe.errors import InputError, read_utf8
from musclepipe.model.parameters import BY_NAME, resolve, unknown_name_error
from musclepipe.model.relations import THESIS_RELATIONS

DEFAULT_FREE = ("se_stiffness", "pe_damping", "pe_stiffness", "muscle_mass", "load_mass")
DEFAULT_RELATIVE = 0.25
FORMS = ("nodes", "table", "hill", "spline")  # nodes: the table (the name prior files used first)
#: Parameters a trial's protocol sets (not unknowns): the clamp's length, the release time.
PROTOCOL = ("ce_initial_length", "release_time")


@dataclass(frozen=True)
class Free:
    name: str
    nominal: float
    low: float
    high: float


@dataclass(frozen=True)
class Prior:
    free: tuple[Free, ...] = ()
    fixed: Mapping[str, float] = field(default_factory=dict)
    form: str = "nodes"
    nodes_cm_s: tuple[float, ...] | None = None  # None: the thesis table's nodes at the frequency
    #: the spline form's knots (cm/s); None: chosen by cross-validation (:mod:`.splinecv`)
    knots_cm_s: tuple[float, ...] | None = None

    def __post_init__(self):
        object.__setattr__(self, "fixed", MappingProxyType(dict(self.fixed)))

    def nodes(self, frequency: int) -> tuple[float, ...]:
        if self.nodes_cm_s is not None:
            return self.nodes_cm_s
        if frequency not in THESIS_RELATIONS.fv:
            raise InputError(f"no thesis fv table at {frequency} Hz; give [fv] velocity_cm_s in the prior")
        return THESIS_RELATIONS.fv[frequency][0]

    def base_overrides(self) -> dict[str, float]:
        """The fixed parameters with the free ones at their nominal values."""
        return {**self.fixed, **{f.name: f.nominal for f in self.free}}


def _free(name: str, nominal: float, relative: float = DEFAULT_RELATIVE, low=None, high=None, where="prior") -> Free:
    lo = nominal * (1 - relative) if low is None else float(low)
    hi = nominal * (1 + relative) if high is None else float(high)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < nominal < hi):
        raise InputError(f"{where}: {name} needs low < nominal < high, got {lo!r} < {nominal!r} < {hi!r}")
    p = BY_NAME[name]
    if (p.positive and lo <= 0) or (p.nonnegative and lo < 0):
        raise InputError(f"{where}: {name} low {lo!r} must be {'> 0' if p.positive else '>= 0'}")
    if p.integer:
        raise InputError(f"{where}: {name} is a whole number; it cannot be a free parameter")
    return Free(name, float(nominal), lo, hi)


def default_prior() -> Prior:
    values = resolve()
    return Prior(tuple(_free(n, values[n]) for n in DEFAULT_FREE))


def _number(where: str, key: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}: {key} {v!r} is not a finite number")
    return float(v)


def _name(where: str, name: str) -> str:
    if name not in BY_NAME:
        raise InputError(f"{where}: {unknown_name_error(name)}")
    if name in PROTOCOL:
        raise InputError(f"{where}: {name} is set by each trial's protocol (the hold length, the release time)")
    return name


def load_prior(path: str | Path) -> Prior:
    """A Prior from PRIORS.toml (module docstring); bad input: one-line InputError."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"prior file {str(path)!r} does not exist")
    try:
        data = tomllib.loads(read_utf8(p, "prior file"))  # not UTF-8: one line
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{p}: not valid TOML ({e})") from None
    where = str(p)
    unknown = set(data) - {"free", "fixed", "fv"}
    if unknown:
        raise InputError(f"{where}: unknown table(s) {', '.join(sorted(unknown))}; expected [free.NAME], [fixed], [fv]")
    fixed = {_name(where, k): _number(where, f"fixed {k}", v) for k, v in dict(data.get("fixed", {})).items()}
    values = resolve(fixed)
    if "free" in data:
        free = []
        for name, entry in dict(data["free"]).items():
            _name(where, name)
            if not isinstance(entry, dict) or set(entry) - {"nominal", "low", "high", "relative"}:
                raise InputError(f"{where}: [free.{name}] takes nominal, low, high, relative")
            e = {k: _number(where, f"{name} {k}", v) for k, v in entry.items()}
            if name in fixed:
                raise InputError(f"{where}: {name} is both free and fixed")
            free.append(_free(name, e.get("nominal", values[name]), e.get("relative", DEFAULT_RELATIVE),
                              e.get("low"), e.get("high"), where))
        free_t = tuple(free)
    else:
        free_t = tuple(_free(n, values[n], where=where) for n in DEFAULT_FREE if n not in fixed)
    fv = dict(data.get("fv", {}))
    if set(fv) - {"form", "velocity_cm_s", "knots_cm_s"}:
        raise InputError(f"{where}: [fv] takes form, velocity_cm_s and knots_cm_s")
    form = fv.get("form", "nodes")
    if form not in FORMS:
        raise InputError(f"{where}: fv form {form!r} is not one of {', '.join(FORMS)}")
    nodes = fv.get("velocity_cm_s")
    if nodes is not None:
        if not isinstance(nodes, list) or len(nodes) < 3:
            raise InputError(f"{where}: fv velocity_cm_s must be a list of at least 3 numbers")
        nodes = tuple(_number(where, "fv velocity_cm_s", v) for v in nodes)
        if any(b <= a for a, b in zip(nodes, nodes[1:])) or 0.0 not in nodes:
            raise InputError(f"{where}: fv velocity_cm_s must increase strictly and include 0")
    knots = fv.get("knots_cm_s")
    if knots is not None:
        if not isinstance(knots, list) or len(knots) < 3:
            raise InputError(f"{where}: fv knots_cm_s must be a list of at least 3 numbers")
        knots = tuple(_number(where, "fv knots_cm_s", v) for v in knots)
        if any(b <= a for a, b in zip(knots, knots[1:])) or 0.0 not in knots or min(knots) >= 0 or max(knots) <= 0:
            raise InputError(f"{where}: fv knots_cm_s must increase strictly, include 0 and a knot on each side of it")
    return Prior(free_t, fixed, form, nodes, knots)


def widened(prior: Prior, sides: Mapping[str, str], factor: float) -> tuple[Prior, list[str]]:
    """The prior with each named parameter's bound on ``sides[name]`` ("low" or "high") moved
    ``factor`` times as far from the nominal value: in log scale for a positive parameter (so a
    low bound stays > 0: 0.75 x nominal widened 4 x is 0.75^4 = 0.32 x, 1.25 x is 2.44 x), else
    linearly, a non-negative one's low bound stopping at 0.  Also one line per change."""
    free, notes = [], []
    for f in prior.free:
        side = sides.get(f.name)
        if side is None:
            free.append(f)
            continue
        p = BY_NAME[f.name]
        old = f.low if side == "low" else f.high
        if old > 0 and f.nominal > 0:
            new = f.nominal * (old / f.nominal) ** factor
        else:
            new = f.nominal + factor * (old - f.nominal)
            if side == "low" and (p.nonnegative or p.positive):
                new = max(new, 0.0)
        free.append(Free(f.name, f.nominal, new if side == "low" else f.low, new if side == "high" else f.high))
        notes.append(f"{f.name} ended on its {side} bound {old:.6g}: bound widened {factor:g} x to {new:.6g}")
    return dataclasses.replace(prior, free=tuple(free)), notes
