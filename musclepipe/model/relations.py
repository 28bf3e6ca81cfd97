"""Force-velocity and force-length relations as data, one table per stimulation frequency.

The thesis's tables (:data:`THESIS_RELATIONS`, the default) already contain the activation scale
(fv(0) = fl(1) = f/100).  Source: §4.3.2.2 (fv, from [12]) and §4.3.2.3 (fl, eq. 4.2 for 100
Hz).  The fv lookup is Simulink's "Interpolation-Extrapolation" (linear extrapolation past the
end nodes, so fv can go negative); fl is zero outside its first and last node (the enabled
subsystem of Fig. 4.29).  A user's tables (:func:`load_relations`, any number of nodes at any
spacing) have the same semantics; the file formats are described in ``docs/extending.md``.
"""

from __future__ import annotations

import csv
import functools
import io
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from musclepipe.errors import InputError, read_utf8

#: The frequencies the thesis has tables for (§4.3.2.2 i).
FREQUENCIES_HZ: tuple[int, ...] = (20, 40, 60, 80, 100)

#: fv input: CE velocity after the filter, cm/s, positive = shortening.
FV_VELOCITY_CM_S: dict[int, tuple[float, ...]] = {
    100: (-44, -33, -22, -11, -5.5, 0, 5.5, 11, 16.5, 22, 27.5, 33, 38.5, 44),
    80: (-44, -33, -22, -11, -5, 0, 5.5, 11, 16.5, 22, 27.5, 33, 38.5),  # -5, not -5.5, in the thesis
    60: (-44, -33, -22, -11, -5.5, 0, 5.5, 11, 16.5, 22, 27.5, 33),
    40: (-44, -33, -22, -11, -5.5, 0, 5.5, 11, 16.5, 22, 27.5),
    20: (-44, -33, -22, -11, -5.5, 0, 5.5, 11, 16.5, 22),
}
FV_FACTOR: dict[int, tuple[float, ...]] = {
    100: (1.3, 1.3, 1.3, 1.29, 1.25, 1, 0.5, 0.3, 0.2, 0.15, 0.10, 0.06, 0.0357, 0),
    80: (1.05, 1.05, 1.05, 1.025, 0.97, 0.8, 0.3667, 0.2335, 0.1556, 0.116675, 0.07334, 0.02778, 0),
    60: (0.80, 0.80, 0.80, 0.78, 0.75, 0.6, 0.31, 0.17, 0.09, 0.0555, 0.032, 0),
    40: (0.53, 0.53, 0.53, 0.525, 0.5, 0.4, 0.17, 0.0905, 0.055, 0.0225, 0),
    20: (0.26, 0.26, 0.26, 0.25, 0.23, 0.2, 0.08, 0.043, 0.019, 0),
}

#: fl input: CE length / Lo.
FL_RATIO: tuple[float, ...] = (0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4)
FL_FACTOR: dict[int, tuple[float, ...]] = {
    100: (0, 0.4375, 0.75, 0.9375, 1, 0.9375, 0.75, 0.4375, 0),
    80: (0, 0.35, 0.6, 0.72, 0.8, 0.72, 0.6, 0.35, 0),
    60: (0, 0.2625, 0.45, 0.5625, 0.6, 0.5625, 0.45, 0.2625, 0),
    40: (0, 0.175, 0.3, 0.36, 0.4, 0.36, 0.3, 0.175, 0),
    20: (0, 0.0875, 0.15, 0.177, 0.2, 0.177, 0.15, 0.0875, 0),
}

#: Vmax = 11 Lo/s = 44 cm/s (§4.3.2.2 ii).
VMAX_CM_S = 44.0

Table = tuple[tuple[float, ...], tuple[float, ...]]  # (nodes, factors)


def interp_extrap(x, y, v):
    """Linear interpolation in the nodes x, linear extrapolation past both ends (Simulink's
    Interpolation-Extrapolation lookup)."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    v = np.asarray(v, float)
    out = np.interp(v, x, y)
    out = np.where(v < x[0], y[0] + (v - x[0]) * (y[1] - y[0]) / (x[1] - x[0]), out)
    return np.where(v > x[-1], y[-1] + (v - x[-1]) * (y[-1] - y[-2]) / (x[-1] - x[-2]), out)


def interp_zero(x, y, r):
    """Linear interpolation in the nodes x, exactly 0 outside [x[0], x[-1]]."""
    r = np.asarray(r, float)
    out = np.interp(r, np.asarray(x, float), np.asarray(y, float))
    return np.where((r < x[0]) | (r > x[-1]), 0.0, out)


@dataclass(frozen=True)
class Relations:
    """fv and fl tables per frequency (Hz): ``fv[f] = (velocity_cm_s nodes, factors)``,
    ``fl[f] = (ratio nodes, factors)``; ``source``: where they came from (a file or "thesis")."""

    fv: Mapping[int, Table]
    fl: Mapping[int, Table]
    source: str = "thesis"

    def __post_init__(self):
        # every Relations is valid, however made: tables checked and stored as tuples of floats
        for rel in ("fv", "fl"):
            tables = {int(f): _check_table(self.source, rel, f, list(x), list(y))
                      for f, (x, y) in dict(getattr(self, rel)).items()}
            object.__setattr__(self, rel, MappingProxyType(tables))
        for f in set(self.fv) ^ set(self.fl):
            missing = "fl" if f in self.fv else "fv"
            raise InputError(f"{self.source}: {f} Hz has no {missing} table (the thesis has none for it)")

    @property
    def frequencies(self) -> tuple[int, ...]:
        """The frequencies with both tables, ascending."""
        return tuple(sorted(set(self.fv) & set(self.fl)))

    def fv_factor(self, frequency: int, velocity_cm_s):
        """fv at the filtered CE velocity (cm/s, positive = shortening), extrapolated linearly."""
        return interp_extrap(*self.fv[frequency], velocity_cm_s)

    def fl_factor(self, frequency: int, ratio):
        """fl at CE length / Lo, zero outside the table's first and last node."""
        return interp_zero(*self.fl[frequency], ratio)

    def tables(self) -> dict:
        """The tables as plain JSON-able data (frequencies as strings)."""
        return {"fv": {str(f): {"velocity_cm_s": list(x), "factor": list(y)} for f, (x, y) in sorted(self.fv.items())},
                "fl": {str(f): {"ratio": list(x), "factor": list(y)} for f, (x, y) in sorted(self.fl.items())}}

    @functools.cached_property
    def digest(self) -> str:
        """"thesis" for the thesis's tables, else ``sha256:`` and 16 hex digits of the tables."""
        if self.is_thesis:
            return "thesis"
        text = json.dumps(self.tables(), sort_keys=True, separators=(",", ":"))
        return "sha256:" + hashlib.sha256(text.encode()).hexdigest()[:16]

    @functools.cached_property  # asked once per frame built: computed once per Relations
    def is_thesis(self) -> bool:
        return dict(self.fv) == dict(THESIS_RELATIONS.fv) and dict(self.fl) == dict(THESIS_RELATIONS.fl)

    def metadata(self) -> str | dict:
        """What a frame's attrs record: "thesis", or the digest with the tables."""
        return "thesis" if self.is_thesis else {"digest": self.digest, "source": self.source, **self.tables()}


def _table(x, y) -> Table:
    return tuple(float(v) for v in x), tuple(float(v) for v in y)

#: The input column of each relation in a file.
INPUT_NAME = {"fv": "velocity_cm_s", "fl": "ratio"}


def _check_table(where: str, relation: str, frequency: int, x: list, y: list) -> Table:
    """One relation's table, or an InputError (one line) naming the file, frequency and node."""
    head = f"{where}: {relation} at {frequency} Hz"
    name = INPUT_NAME[relation]
    if len(x) != len(y):
        raise InputError(f"{head}: {len(x)} {name} nodes but {len(y)} factors")
    if len(x) < 2:
        raise InputError(f"{head}: needs at least 2 nodes, has {len(x)}")
    for i, (a, b) in enumerate(zip(x, y)):
        for label, v in ((name, a), ("factor", b)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"{head}, node {i}: {label} {v!r} is not a finite number")
        if i and not a > x[i - 1]:
            raise InputError(f"{head}, node {i}: {name} {a!r} is not above the node before ({x[i - 1]!r}); "
                             "nodes must be strictly increasing")
    table = _table(x, y)
    if relation == "fv":
        at0 = float(interp_extrap(*table, 0.0))
        if not at0 > 0.0:
            raise InputError(f"{head}: fv(0) = {at0!r} must be > 0 (the isometric force)")
    return table


def _frequency(where: str, relation: str, key: object) -> int:
    try:
        f = float(key)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        f = math.nan
    if not (math.isfinite(f) and f == int(f) and f > 0):
        raise InputError(f"{where}: {relation} frequency {key!r} is not a whole number of Hz > 0")
    return int(f)


def _from_toml(path: Path) -> dict[str, dict[int, tuple[list, list]]]:
    try:
        data = tomllib.loads(read_utf8(path, "relations file"))
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{path}: not valid TOML ({e})") from None
    out: dict[str, dict[int, tuple[list, list]]] = {"fv": {}, "fl": {}}
    for relation, body in data.items():
        if relation not in out or not isinstance(body, dict):
            raise InputError(f"{path}: unknown table {relation!r}; expected [fv.FREQUENCY] or [fl.FREQUENCY]")
        for key, entry in body.items():
            f = _frequency(str(path), relation, key)
            name = INPUT_NAME[relation]
            if not isinstance(entry, dict) or set(entry) != {name, "factor"}:
                raise InputError(f"{path}: {relation} at {key} Hz needs exactly the keys {name} and factor")
            x, y = entry[name], entry["factor"]
            if not isinstance(x, list) or not isinstance(y, list):
                raise InputError(f"{path}: {relation} at {key} Hz: {name} and factor must be lists of numbers")
            out[relation][f] = (x, y)
    return out


def _from_csv(path: Path) -> dict[str, dict[int, tuple[list, list]]]:
    out: dict[str, dict[int, tuple[list, list]]] = {"fv": {}, "fl": {}}
    with io.StringIO(read_utf8(path, "relations file"), newline="") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is None or [c.strip() for c in reader.fieldnames] != ["relation", "frequency_hz", "x", "factor"]:
            raise InputError(f"{path}: the header must be relation,frequency_hz,x,factor")
        for line, row in enumerate(reader, start=2):
            relation = (row["relation"] or "").strip()
            if relation not in out:
                raise InputError(f"{path}, line {line}: relation {relation!r} is not fv or fl")
            f = _frequency(f"{path}, line {line}", relation, (row["frequency_hz"] or "").strip())
            x, y = out[relation].setdefault(f, ([], []))
            for target, label in ((x, "x"), (y, "factor")):
                raw = (row[label] or "").strip()
                try:
                    target.append(float(raw))
                except ValueError:
                    raise InputError(f"{path}, line {line}: {label} {raw!r} is not a number") from None
    return out


THESIS_RELATIONS = Relations(
    fv={f: (FV_VELOCITY_CM_S[f], FV_FACTOR[f]) for f in FREQUENCIES_HZ},
    fl={f: (FL_RATIO, FL_FACTOR[f]) for f in FREQUENCIES_HZ},
)


def fv(frequency: int, velocity_cm_s):
    """The thesis's force-velocity factor with linear extrapolation (numpy reference of the kernel lookup)."""
    return THESIS_RELATIONS.fv_factor(frequency, velocity_cm_s)


def fl(frequency: int, ratio):
    """The thesis's force-length factor, exactly 0 outside [0.6, 1.4]."""
    return THESIS_RELATIONS.fl_factor(frequency, ratio)


def load_relations(path: str | Path) -> Relations:
    """fv/fl tables from a TOML or CSV file (``docs/extending.md``); frequencies the file does
    not give keep the thesis's tables.  Bad input: one-line :class:`InputError`."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"relations file {str(path)!r} does not exist")
    suffix = p.suffix.lower()
    if suffix == ".toml":
        raw = _from_toml(p)
    elif suffix == ".csv":
        raw = _from_csv(p)
    else:
        raise InputError(f"relations file {str(path)!r}: expected a .toml or .csv file")
    tables = {rel: dict(getattr(THESIS_RELATIONS, rel)) for rel in ("fv", "fl")}
    for rel, by_f in raw.items():
        tables[rel].update(by_f)
    return Relations(tables["fv"], tables["fl"], source=str(p))


def as_relations(relations: object) -> Relations:
    """None (the thesis's tables), a :class:`Relations` or a path to a relations file."""
    if relations is None:
        return THESIS_RELATIONS
    if isinstance(relations, Relations):
        return relations
    if isinstance(relations, (str, Path)):
        return load_relations(relations)
    raise InputError(f"relations {relations!r} is not a Relations or a path to a .toml/.csv file")


def check_frequency(frequency: object, relations: Relations = THESIS_RELATIONS) -> int:
    """The base frequency (Hz) as an int, one of those the relations have tables for."""
    try:
        f = float(frequency)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        f = math.nan
    allowed = relations.frequencies
    if isinstance(frequency, bool) or not math.isfinite(f) or f not in allowed:
        which = "the thesis's tables" if relations.is_thesis else f"the tables of {relations.source}"
        raise InputError(f"frequency {frequency!r} Hz is not one of {', '.join(str(x) for x in allowed)} ({which})")
    return int(f)
