"""Sweep configs: TOML (``tomllib``) plus Hydra-style overrides -> a validated :class:`SweepConfig`.

Shape (every axis takes one value or a list; a list makes it a grid axis)::

    [sweep]
    name = "example"                 # default: the file's stem
    models = [2, 4]
    frequencies = [20, 40, 60, 80, 100]
    loads = [0.0, 1.0, 2.0]          # N; or {start = 0, stop = 10, step = 0.5} (stop included
                                     #    when on the grid) or {start = 0, stop = 7.77, num = 16}
    duration = 2.0                   # s; default: the thesis's for each model
    twitch = false                   # single twitch at t = 0 instead of a tetanus
    end = "free"                     # fixed | free | held-then-free; default: the model's
    reflex_phase = "product"         # product (thesis) | integrated (Models 7-8)
    release_time = 1.0               # s, Model 9 (a parameter: same as set.release_time)
    substeps = 1                     # RK4 steps per 1e-4 s; default: from the parameters
    [sweep.set]                      # parameter overrides (`musclepipe params` lists them)
    se_stiffness = [1500, 3000]
    [sweep.output]                   # what each run's file keeps (default: everything)
    every = 1                        # keep every n-th sample (1: full 1e-4 s resolution)
    precision = "float64"            # or "float32"
    columns = "all"                  # or a list of column names (time_s is always kept)
    [[sweep.grid]]                   # optional: several grids, each inheriting the keys above
    label = "Fig 5.5"                #   and overriding what it sets (its `set` merges key by key)
    models = 1
    set = {pe_rest_length = 0.030}

Every problem raises :class:`ConfigError` (an :class:`~musclepipe.errors.InputError`) with one
line naming the file, the key and the value.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from musclepipe.errors import InputError
from musclepipe.model.catalogue import End, get_model
from musclepipe.model.parameters import BY_NAME, check_number, resolve
from musclepipe.model.protocols import ReflexPhase
from musclepipe.numerics.solve import check_frequency
from musclepipe.pipeline.errors import ConfigError, OverrideError
from musclepipe.pipeline.overrides import Override, parse_overrides

#: keys of [sweep] that are axes (also allowed in [[sweep.grid]]), in expansion order
AXES = ("models", "frequencies", "loads", "duration", "twitch", "end", "reflex_phase", "substeps")
SWEEP_KEYS = ("name", "description", "set", "output", "grid", "release_time") + AXES
GRID_KEYS = ("label", "set", "release_time") + AXES
OUTPUT_KEYS = ("every", "precision", "columns")
PRECISIONS = ("float64", "float32")

#: Columns of a run's file besides the sweep's own (run_id, load_N): what simulate() returns.
FRAME_COLUMNS = (
    "time_s", "total_length_mm", "ce_length_mm", "ce_velocity_cm_s", "ce_velocity_filtered_cm_s",
    "se_force_N", "se_left_force_N", "ce_force_N", "fv_factor", "fl_factor", "spindle_se_length_mm",
    "spindle_force_N", "spindle_se_velocity_filtered_mm_s", "ia_rate_hz", "stimulus_frequency_hz",
    "work_ce_J", "work_load_J", "dissipated_J", "stored_energy_change_J", "stimulus_count",
)

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._\-]{0,99}$")
_ENDS = {"fixed": End.FIXED, "free": End.FREE, "held-then-free": End.HELD_THEN_FREE,
         "held_then_free": End.HELD_THEN_FREE}
_PHASES = {"product": ReflexPhase.PRODUCT, "integrated": ReflexPhase.INTEGRATED}


@dataclass(frozen=True)
class Output:
    every: int = 1
    precision: str = "float64"
    columns: tuple[str, ...] | None = None  # None: all

    def canonical(self) -> dict:
        return {"every": self.every, "precision": self.precision,
                "columns": None if self.columns is None else list(self.columns)}


@dataclass(frozen=True)
class Grid:
    index: int
    label: str | None
    models: tuple[int, ...]
    frequencies: tuple[int, ...]
    loads: tuple[float, ...]
    duration: tuple[float | None, ...]  # None: the model's thesis duration
    twitch: tuple[bool, ...]
    end: tuple[str | None, ...]  # canonical End name (lower case), None: the model's
    reflex_phase: tuple[str, ...]
    substeps: tuple[int | None, ...]  # None: auto from the parameters
    params: tuple[tuple[str, tuple[float, ...]], ...]  # sorted by name

    def axes(self) -> list[tuple[str, tuple]]:
        return [(a, getattr(self, a)) for a in AXES] + [(f"set.{k}", v) for k, v in self.params]

    @property
    def size(self) -> int:
        return math.prod(len(v) for _, v in self.axes())


@dataclass(frozen=True)
class SweepConfig:
    name: str
    path: str | None
    source_sha256: str | None
    overrides: tuple[str, ...]
    grids: tuple[Grid, ...]
    output: Output = field(default_factory=Output)
    description: str = ""


# ----------------------------------------------------------------------------- loading


def load_config(path: str | Path, overrides=()) -> SweepConfig:
    """Read a TOML file, apply overrides, validate.  :class:`ConfigError` on any problem."""
    p = Path(path)
    try:
        raw_bytes = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"config file {str(p)!r} not found") from None
    except IsADirectoryError:
        raise ConfigError(f"config {str(p)!r} is a directory, not a TOML file") from None
    except OSError as exc:
        raise ConfigError(f"cannot read config {str(p)!r}: {exc.strerror or exc}") from None
    try:
        text = raw_bytes.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not UTF-8 text") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: malformed TOML: {exc}") from None
    return config_from_dict(raw, overrides, path=str(p), source_sha256=hashlib.sha256(raw_bytes).hexdigest(),
                            default_name=p.stem)


def config_from_dict(raw: dict, overrides=(), *, path: str | None = None, source_sha256: str | None = None,
                     default_name: str = "sweep") -> SweepConfig:
    where = f"{path}: " if path else ""
    try:
        parsed = parse_overrides(list(overrides))
    except OverrideError as exc:
        raise ConfigError(str(exc)) from None
    raw = copy.deepcopy(raw)
    try:
        _check_top(raw)
        selections: dict = {}
        for ov in parsed:
            _apply_override(raw["sweep"], ov, selections)
        return _validate(raw["sweep"], default_name, path, source_sha256, tuple(overrides), selections)
    except ConfigError as exc:
        if str(exc).startswith("override "):
            raise
        raise ConfigError(f"{where}{exc}") from None


def _suggest(word: str, choices) -> str:
    close = difflib.get_close_matches(word, list(choices), n=2, cutoff=0.6)
    return f"; did you mean {' or '.join(close)}?" if close else ""


def _check_top(raw: dict) -> None:
    extra = [k for k in raw if k != "sweep"]
    if extra:
        raise ConfigError(f"unknown top-level key {extra[0]!r} (everything goes under [sweep])")
    if "sweep" not in raw:
        raise ConfigError("no [sweep] table")
    if not isinstance(raw["sweep"], dict):
        raise ConfigError("'sweep' must be a table ([sweep])")


# ----------------------------------------------------------------------------- overrides


def _override_target(ov: Override) -> tuple[str, str | None]:
    """(section, key): section is 'field', 'set' or 'output'."""
    key = list(ov.key)
    if key and key[0] == "sweep":
        key = key[1:]
    dotted = ".".join(key)
    if len(key) == 1 and key[0] in AXES + ("name", "description"):
        return "field", key[0]
    if len(key) == 1 and key[0] == "release_time":
        return "set", "release_time"
    if len(key) == 1 and key[0] in BY_NAME:
        return "set", key[0]
    if len(key) == 2 and key[0] == "set":
        if key[1] not in BY_NAME:
            raise ConfigError(f"override {ov.text!r}: unknown parameter {key[1]!r}{_suggest(key[1], BY_NAME)}")
        return "set", key[1]
    if len(key) == 2 and key[0] == "output":
        if key[1] not in OUTPUT_KEYS:
            raise ConfigError(f"override {ov.text!r}: unknown key {dotted!r}{_suggest(key[1], OUTPUT_KEYS)}")
        return "output", key[1]
    if key and key[0] == "grid":
        raise ConfigError(f"override {ov.text!r}: grid entries cannot be addressed; an override of KEY "
                          "applies to [sweep] and to every [[sweep.grid]] that sets KEY")
    choices = list(AXES) + ["name", "release_time"] + list(BY_NAME)
    raise ConfigError(f"override {ov.text!r}: unknown key {dotted!r}{_suggest(dotted, choices)}")


#: keys that, overridden, *select* among the values of a grid that sets them (see _validate)
SELECT_KEYS = ("models", "frequencies")


def _apply_override(sweep: dict, ov: Override, selections: dict) -> None:
    """Apply one override to the raw [sweep] table.  An override replaces KEY in [sweep] and in
    every [[sweep.grid]] that sets KEY, except models and frequencies: in a grid that sets them
    the override selects among the grid's own values (``selections``), so that
    ``thesis.toml models=9`` means the thesis's Model-9 runs."""
    section, key = _override_target(ov)
    grids = sweep.get("grid", [])
    grids = grids if isinstance(grids, list) else []
    if section == "output":
        out = sweep.setdefault("output", {})
        if not isinstance(out, dict):
            raise ConfigError("sweep.output must be a table")
        if ov.op == "delete":
            out.pop(key, None)
        else:
            out[key] = ov.value
        return
    if section == "set":
        tables = [sweep] + [g for g in grids if isinstance(g, dict)]
        for i, t in enumerate(tables):
            alias = t.pop("release_time", None) if key == "release_time" else None
            st = t.get("set")
            if st is None and (i == 0 or alias is not None):
                st = t.setdefault("set", {})
            if not isinstance(st, dict):
                continue
            if ov.op == "delete":
                st.pop(key, None)
            elif i == 0 or key in st or alias is not None:
                st[key] = ov.value
        return
    if key in SELECT_KEYS:
        if ov.op == "delete":
            selections.pop(key, None)
            targets = [sweep] + [g for g in grids if isinstance(g, dict) and key in g]
        else:
            selections[key] = ov.value
            targets = [sweep]
    else:
        targets = [sweep] + [g for g in grids if isinstance(g, dict) and key in g]
    for t in targets:
        if ov.op == "delete":
            t.pop(key, None)
        else:
            t[key] = ov.value


# ----------------------------------------------------------------------------- validation


def _type_name(v) -> str:
    return {bool: "boolean", int: "integer", float: "number", str: "string", list: "list",
            dict: "table"}.get(type(v), type(v).__name__)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _range_table(loc: str, t: dict, integer: bool) -> list:
    allowed = ("start", "stop", "step", "num")
    for k in t:
        if k not in allowed:
            raise ConfigError(f"{loc}: unknown key {k!r} in a range table (start, stop and step or num){_suggest(k, allowed)}")
    for k in ("start", "stop"):
        if k not in t:
            raise ConfigError(f"{loc}: a range table needs {k!r} (start, stop and step or num)")
    if ("step" in t) == ("num" in t):
        raise ConfigError(f"{loc}: a range table needs exactly one of 'step' or 'num'")
    for k, v in t.items():
        if not _is_number(v):
            raise ConfigError(f"{loc}.{k}: expected a number, got {_type_name(v)} {v!r}")
        if not math.isfinite(v):
            raise ConfigError(f"{loc}.{k} = {v!r} is not a finite number")
    start, stop = t["start"], t["stop"]
    if "num" in t:
        num = t["num"]
        if not isinstance(num, int) or num < 1:
            raise ConfigError(f"{loc}.num = {num!r} must be a whole number >= 1")
        if num == 1:
            return [start]
        vals = [float(f"{start + (stop - start) * i / (num - 1):.12g}") + 0.0 for i in range(num)]
        return [int(v) for v in vals] if integer and all(v == int(v) for v in vals) else vals
    step = t["step"]
    if step == 0:
        raise ConfigError(f"{loc}.step must not be 0")
    # stop included when it lies on the grid (within 1e-9 steps)
    n = math.floor((stop - start) / step + 1e-9) + 1
    if n > 1_000_000:
        raise ConfigError(f"{loc}: range from {start!r} to {stop!r} by {step!r} has {n} values (at most 1,000,000)")
    vals = [float(f"{start + i * step:.12g}") + 0.0 for i in range(max(0, n))]
    if all(isinstance(v, int) for v in (start, step)):
        vals = [int(v) for v in vals]
    if not vals:
        raise ConfigError(f"{loc}: range from {start!r} to {stop!r} by {step!r} is empty")
    return vals


def _values(loc: str, raw, integer: bool = False) -> list:
    if isinstance(raw, dict):
        vals = _range_table(loc, raw, integer)
    elif isinstance(raw, list):
        vals = raw
    else:
        vals = [raw]
    if not vals:
        raise ConfigError(f"{loc} is empty (an axis needs at least one value)")
    return vals


def _axis(loc: str, raw, check, *, integer: bool = False) -> tuple:
    vals = _values(loc, raw, integer)
    out = []
    seen: dict = {}
    for i, v in enumerate(vals):
        vloc = f"{loc}[{i}]" if isinstance(raw, (list, dict)) else loc
        if isinstance(v, (list, dict)):
            raise ConfigError(f"{vloc}: expected a single value, got a {_type_name(v)}")
        try:
            c = check(v)
        except InputError as exc:
            raise ConfigError(f"{vloc}: {exc}") from None
        if c in seen:
            raise ConfigError(f"{loc} has the value {v!r} twice (positions {seen[c]} and {i})")
        seen[c] = i
        out.append(c)
    return tuple(out)


def _number(label: str, unit: str, **kw):
    def check(v):
        if not _is_number(v):
            raise InputError(f"expected a number ({unit}), got {_type_name(v)} {v!r}")
        return check_number(label, v, unit, **kw) + 0.0
    return check


def _model(v):
    if not isinstance(v, int) or isinstance(v, bool):
        raise InputError(f"expected a model number 1-9, got {_type_name(v)} {v!r}")
    return get_model(v).number


def _frequency(v):
    if not _is_number(v):
        raise InputError(f"expected a frequency in Hz, got {_type_name(v)} {v!r}")
    return check_frequency(v)


def _bool(v):
    if not isinstance(v, bool):
        raise InputError(f"expected true or false, got {_type_name(v)} {v!r}")
    return v


def _choice(kind: str, table: dict):
    def check(v):
        if not isinstance(v, str) or v.lower() not in table:
            names = ", ".join(k for k in table if "_" not in k)
            got = f"{_type_name(v)} {v!r}" if not isinstance(v, str) else repr(v)
            raise InputError(f"{kind} {got} is not one of {names}")
        return table[v.lower()].name.lower()
    return check


def _duration(v):
    if not _is_number(v):
        raise InputError(f"expected a duration in s, got {_type_name(v)} {v!r}")
    return check_number("duration", v, "s", positive=True) + 0.0


def _substeps(v):
    if not _is_number(v):
        raise InputError(f"expected a whole number of RK4 steps, got {_type_name(v)} {v!r}")
    return int(check_number("substeps", v, "RK4 steps per sample interval", positive=True, integer=True))


def _param(name: str):
    def check(v):
        if not _is_number(v):
            raise InputError(f"expected a number ({BY_NAME[name].unit}), got {_type_name(v)} {v!r}")
        return resolve({name: v})[name] + 0.0
    return check


_CHECKS = {
    "models": (_model, True),
    "frequencies": (_frequency, True),
    "loads": (_number("load", "N"), False),
    "duration": (_duration, False),
    "twitch": (_bool, False),
    "end": (_choice("end", _ENDS), False),
    "reflex_phase": (_choice("reflex_phase", _PHASES), False),
    "substeps": (_substeps, True),
}


def _check_keys(loc: str, table: dict, allowed) -> None:
    for k in table:
        if k not in allowed:
            hint = _suggest(k, allowed)
            if not hint and k in BY_NAME:
                hint = f"; parameters go in [{loc}.set]" if loc == "sweep" else "; parameters go in its set table"
            raise ConfigError(f"unknown key {loc}.{k}{hint}")


def _set_table(loc: str, table: dict) -> dict:
    st = table.get("set", {})
    if not isinstance(st, dict):
        raise ConfigError(f"{loc}.set must be a table of parameter = value(s), got {_type_name(st)}")
    st = dict(st)
    if "release_time" in table:
        if "release_time" in st:
            raise ConfigError(f"{loc}: release_time is given both as {loc}.release_time and {loc}.set.release_time")
        st["release_time"] = table["release_time"]
    for name in st:
        if name not in BY_NAME:
            raise ConfigError(f"{loc}.set: unknown parameter {name!r}{_suggest(name, BY_NAME)}")
    return st


def _output(raw) -> Output:
    if raw is None:
        return Output()
    if not isinstance(raw, dict):
        raise ConfigError(f"sweep.output must be a table, got {_type_name(raw)}")
    _check_keys("sweep.output", raw, OUTPUT_KEYS)
    every = raw.get("every", 1)
    if not isinstance(every, int) or isinstance(every, bool) or every < 1:
        raise ConfigError(f"sweep.output.every = {every!r} must be a whole number >= 1 (1 keeps every 1e-4 s sample)")
    precision = raw.get("precision", "float64")
    if precision not in PRECISIONS:
        raise ConfigError(f"sweep.output.precision = {precision!r} is not one of {', '.join(PRECISIONS)}")
    cols = raw.get("columns", "all")
    if cols == "all":
        columns = None
    else:
        if not isinstance(cols, list) or not cols:
            raise ConfigError("sweep.output.columns must be \"all\" or a non-empty list of column names")
        for c in cols:
            if not isinstance(c, str) or c not in FRAME_COLUMNS:
                raise ConfigError(f"sweep.output.columns: unknown column {c!r}{_suggest(str(c), FRAME_COLUMNS)}")
        columns = tuple(c for c in FRAME_COLUMNS if c in set(cols) | {"time_s"})
    return Output(every, precision, columns)


def _validate(sweep: dict, default_name: str, path, sha, overrides, selections=None) -> SweepConfig:
    selections = selections or {}
    _check_keys("sweep", sweep, SWEEP_KEYS)
    name = sweep.get("name", default_name)
    if not isinstance(name, str) or not _NAME.match(name):
        raise ConfigError(f"sweep.name = {name!r} must be 1-100 letters, digits, '.', '_' or '-'")
    desc = sweep.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError(f"sweep.description must be a string, got {_type_name(desc)}")
    output = _output(sweep.get("output"))
    base_set = _set_table("sweep", sweep)
    raw_grids = sweep.get("grid")
    if raw_grids is None:
        entries = [({}, "sweep")]
    else:
        if not isinstance(raw_grids, list) or not all(isinstance(g, dict) for g in raw_grids):
            raise ConfigError("sweep.grid must be an array of tables ([[sweep.grid]])")
        if not raw_grids:
            raise ConfigError("sweep.grid is empty (an array of tables needs at least one [[sweep.grid]])")
        entries = [(g, f"sweep.grid[{i}]") for i, g in enumerate(raw_grids)]
    grids = []
    for index, (g, loc) in enumerate(entries):
        if g:
            _check_keys(loc, g, GRID_KEYS)
        label = g.get("label")
        if label is not None and not isinstance(label, str):
            raise ConfigError(f"{loc}.label must be a string, got {_type_name(label)}")
        merged = {k: sweep[k] for k in AXES if k in sweep}
        merged.update({k: g[k] for k in AXES if k in g})
        st = dict(base_set)
        st.update(_set_table(loc, g) if g else {})
        axes = {}
        for a in AXES:
            a_loc = f"{loc}.{a}" if a in g else f"sweep.{a}"
            check, integer = _CHECKS[a]
            if a not in merged:
                if a in ("models", "frequencies"):
                    raise ConfigError(f"{loc}: no {a} (set sweep.{a}" + (f" or {loc}.{a})" if g else ")"))
                axes[a] = {"loads": (0.0,), "twitch": (False,), "reflex_phase": ("product",)}.get(a, (None,))
                continue
            axes[a] = _axis(a_loc, merged[a], check, integer=integer)
            if a in selections and a in g:  # an override selects among this grid's own values
                chosen = set(_axis(f"override {a}", selections[a], check, integer=integer))
                axes[a] = tuple(v for v in axes[a] if v in chosen)
        if any(not axes[a] for a in SELECT_KEYS):
            continue  # the overrides select nothing of this grid
        params = []
        for pname in sorted(st):
            p_loc = f"{loc}.set.{pname}" if (g and pname in (g.get("set") or {})) else f"sweep.set.{pname}"
            params.append((pname, _axis(p_loc, st[pname], _param(pname), integer=BY_NAME[pname].integer)))
        grids.append(Grid(index=index, label=label, params=tuple(params), **axes))
    if not grids:
        sel = " ".join(f"{k}={v}" for k, v in selections.items())
        raise ConfigError(f"the overrides {sel} select no grid of the sweep (each grid sets its own models/frequencies)")
    return SweepConfig(name=name, path=path, source_sha256=sha, overrides=overrides, grids=tuple(grids),
                       output=output, description=desc)
