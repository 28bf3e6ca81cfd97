"""Sweep configs: TOML (``tomllib``) plus Hydra overrides (:mod:`.overrides`) -> a validated
:class:`SweepConfig`; what each axis may hold, and ranges, are in :mod:`.axes`.

Shape (every axis takes one value or a list; a list makes it a grid axis)::

    [sweep]
    name = "example"                 # default: the file's stem
    models = [2, 4]
    frequencies = [20, 40, 60, 80, 100]
    loads = [0.0, 1.0, 2.0]          # N; or {start = 0, stop = 10, step = 0.5} (0 .. 9.5: the
                                     #    stop excluded, as in range()) or {start = 0,
                                     #    stop = 7.77, num = 16} (both ends included)
    duration = 2.0                   # s; default: the thesis's for each model
    twitch = false                   # single twitch at t = 0 instead of a tetanus
    end = "free"                     # fixed | free | held-then-free; default: the model's
    reflex_phase = "product"         # product (thesis) | integrated (Models 7-8)
    release_time = 1.0               # s, Model 9 (a parameter: same as set.release_time)
    substeps = 1                     # RK4 steps per 1e-4 s; default: from the parameters
    excitation = 0.5                 # drive the CE by an activation state instead of the twitch
                                     #    train: a level 0-1 or {times = [...], levels = [...]}
                                     #    (piecewise linear; one per grid, not an axis)
    [sweep.set]                      # parameter overrides (`musclepipe params` lists them)
    se_stiffness = [1500, 3000]
    [sweep.output]                   # what each run's file keeps (default: everything)
    traces = true                    # false: summary rows only (DIR/summary), no run files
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
import hashlib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from musclepipe.errors import InputError
from musclepipe.model.protocols import Excitation, as_excitation
from musclepipe.model.parameters import BY_NAME
from musclepipe.numerics.layout import COLUMN_NAMES as COLUMNS
from musclepipe.pipeline.axes import (
    AXES,
    CHECKS,
    GRID_KEYS,
    OUTPUT_KEYS,
    SELECT_KEYS,
    SWEEP_KEYS,
    axis,
    param_check,
    suggest,
    type_name,
)
from musclepipe.pipeline.errors import ConfigError
from musclepipe.pipeline.overrides import apply_override, parse_overrides
from musclepipe.pipeline.shipped import not_found_hint, resolve

PRECISIONS = ("float64", "float32")

#: Columns of a run's file besides the sweep's own (run_id, load_N): what simulate() returns.
FRAME_COLUMNS = ("time_s",) + COLUMNS

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._\-]{0,99}$")


@dataclass(frozen=True)
class Output:
    every: int = 1
    precision: str = "float64"
    columns: tuple[str, ...] | None = None  # None: all
    #: False: summary rows only.  Not part of the run id (not in :meth:`canonical`): a
    #: summarised run and a traced one are the same simulation, so a later sweep with traces
    #: adds the trace files to runs that only have their summary
    traces: bool = True
    #: False (summaries only): no energy residual (NaN), its work and dissipation terms not
    #: integrated.  Not part of the run id either: the same simulation, less of its bookkeeping
    energy: bool = True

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
    excitation: Excitation | None = None  # None: the thesis's twitch train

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
    relations: tuple | None = None  # packed fv/fl tables (pack_relations), None: the thesis's


def pack_relations(rel) -> tuple | None:
    """A Relations as plain tuples (picklable for the workers, hashable), None for the thesis's."""
    if rel.is_thesis:
        return None
    return (rel.source, tuple((f, x, y) for f, (x, y) in sorted(rel.fv.items())),
            tuple((f, x, y) for f, (x, y) in sorted(rel.fl.items())))


def unpack_relations(packed: tuple | None):
    from musclepipe.model.relations import THESIS_RELATIONS, Relations

    if packed is None:
        return THESIS_RELATIONS
    source, fv, fl = packed
    return Relations({f: (x, y) for f, x, y in fv}, {f: (x, y) for f, x, y in fl}, source=source)


def _relations(sweep: dict, path: str | None) -> tuple | None:
    """``relations = "FILE"`` (.toml or .csv, relative to the config's folder): fv/fl tables
    replacing the thesis's at the frequencies the file gives (docs/extending.md)."""
    if "relations" not in sweep:
        return None
    value = sweep["relations"]
    if not isinstance(value, str) or not value:
        raise ConfigError(f"sweep.relations must be the path of a .toml or .csv file, got {type_name(value)}")
    from musclepipe.model.relations import load_relations

    file = Path(value)
    if not file.is_absolute() and path is not None:
        file = Path(path).parent / file
    try:
        return pack_relations(load_relations(file))
    except InputError as exc:
        raise ConfigError(f"sweep.relations: {exc}") from None


# ----------------------------------------------------------------------------- loading


def load_config(path: str | Path, overrides=()) -> SweepConfig:
    """Read a TOML file (or a shipped config by name, :func:`.shipped.resolve`), apply overrides,
    validate.  :class:`ConfigError` on any problem."""
    p = resolve(path)
    try:
        raw_bytes = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"config file {str(p)!r} not found{not_found_hint(p)}") from None
    except IsADirectoryError:
        raise ConfigError(f"config {str(p)!r} is a directory, not a TOML file") from None
    except OSError as exc:
        raise ConfigError(f"cannot read config {str(p)!r}: {exc.strerror or exc}") from None
    try:
        text = raw_bytes.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not UTF-8 text") from None
    if _LONG_DOTTED_KEY.search(text):  # tomllib takes time quadratic in a dotted key's length
        raise ConfigError(f"{p}: {_TOO_DEEP}")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: malformed TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise ConfigError(f"{p}: {_TOO_DEEP}") from None
    return config_from_dict(raw, overrides, path=str(p), source_sha256=hashlib.sha256(raw_bytes).hexdigest(),
                            default_name=p.stem)


def config_from_dict(raw: dict, overrides=(), *, path: str | None = None, source_sha256: str | None = None,
                     default_name: str = "sweep") -> SweepConfig:
    where = f"{path}: " if path else ""
    check_nesting(raw, where)  # before anything recursive (deepcopy, validation) walks it
    parsed = parse_overrides(list(overrides))
    raw = copy.deepcopy(raw)
    try:
        _check_top(raw)
        selections: dict = {}
        for ov in parsed:
            apply_override(raw["sweep"], ov, selections)
        return _validate(raw["sweep"], default_name, path, source_sha256, tuple(overrides), selections)
    except ConfigError as exc:
        if str(exc).startswith("override "):
            raise
        raise ConfigError(f"{where}{exc}") from None


#: Deepest nesting of tables and arrays a config may have (the deepest meaningful one,
#: [[sweep.grid]] set = {x = [..]}, is 5 deep).  Deeper ones are refused before Python's
#: recursion limit can turn them into a RecursionError traceback.
MAX_NESTING = 32
_TOO_DEEP = f"tables or arrays are nested too deeply (at most {MAX_NESTING} levels; dotted keys count)"
#: Dotted parts of a key that are refused from the text, before tomllib sees it: its time is
#: quadratic in a dotted key's length (a 10,000-part key takes seconds), so the
#: shorter ones (MAX_NESTING to this) are parsed and refused by check_nesting.  The scan does not
#: tell strings from keys: text of 256 dotted words anywhere is refused too (a limit, documented).
MAX_DOTTED_PARTS = 256
_LONG_DOTTED_KEY = re.compile(r"""(?:(?:[A-Za-z0-9_-]+|"[^"\n]*"|'[^'\n]*')[ \t]*\.[ \t]*){%d}"""
                              % MAX_DOTTED_PARTS)


def check_nesting(raw, where: str = "") -> None:
    """Refuse a parsed config nested more than :data:`MAX_NESTING` deep, without recursion."""
    stack = [(raw, 1)]
    while stack:
        obj, depth = stack.pop()
        if depth > MAX_NESTING:
            raise ConfigError(f"{where}{_TOO_DEEP}")
        items = obj.values() if isinstance(obj, dict) else obj
        stack.extend((v, depth + 1) for v in items if isinstance(v, (dict, list)))


def _check_top(raw: dict) -> None:
    extra = [k for k in raw if k != "sweep"]
    if extra:
        raise ConfigError(f"unknown top-level key {extra[0]!r} (everything goes under [sweep])")
    if "sweep" not in raw:
        raise ConfigError("no [sweep] table")
    if not isinstance(raw["sweep"], dict):
        raise ConfigError("'sweep' must be a table ([sweep])")


# ----------------------------------------------------------------------------- validation


def _check_keys(loc: str, table: dict, allowed) -> None:
    for k in table:
        if k not in allowed:
            hint = suggest(k, allowed)
            if not hint and k in BY_NAME:
                hint = f"; parameters go in [{loc}.set]" if loc == "sweep" else "; parameters go in its set table"
            raise ConfigError(f"unknown key {loc}.{k}{hint}")


def _set_table(loc: str, table: dict) -> dict:
    st = table.get("set", {})
    if not isinstance(st, dict):
        raise ConfigError(f"{loc}.set must be a table of parameter = value(s), got {type_name(st)}")
    st = dict(st)
    if "release_time" in table:
        if "release_time" in st:
            raise ConfigError(f"{loc}: release_time is given both as {loc}.release_time and {loc}.set.release_time")
        st["release_time"] = table["release_time"]
    for name in st:
        if name not in BY_NAME:
            raise ConfigError(f"{loc}.set: unknown parameter {name!r}{suggest(name, BY_NAME)}")
    return st


def _output(raw) -> Output:
    if raw is None:
        return Output()
    if not isinstance(raw, dict):
        raise ConfigError(f"sweep.output must be a table, got {type_name(raw)}")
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
                raise ConfigError(f"sweep.output.columns: unknown column {c!r}{suggest(str(c), FRAME_COLUMNS)}")
        columns = tuple(c for c in FRAME_COLUMNS if c in set(cols) | {"time_s"})
    traces = raw.get("traces", True)
    if not isinstance(traces, bool):
        raise ConfigError(f"sweep.output.traces = {traces!r} must be true or false (false: summaries only)")
    energy = raw.get("energy", True)
    if not isinstance(energy, bool):
        raise ConfigError(f"sweep.output.energy = {energy!r} must be true or false (false: no energy residual)")
    if not energy and traces:
        raise ConfigError("sweep.output.energy = false is for summaries only (traces = false): a traced run's "
                          "energy columns cost nothing more")
    return Output(every, precision, columns, traces, energy)


def _excitation(loc: str, grid: dict, sweep: dict) -> Excitation | None:
    """The grid's excitation (its own, else the sweep's), checked."""
    where, raw = (f"{loc}.excitation", grid["excitation"]) if "excitation" in grid else ("sweep.excitation", sweep.get("excitation"))
    try:
        return as_excitation(raw)
    except InputError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _validate(sweep: dict, default_name: str, path, sha, overrides, selections=None) -> SweepConfig:
    selections = selections or {}
    _check_keys("sweep", sweep, SWEEP_KEYS)
    name = sweep.get("name", default_name)
    if not isinstance(name, str) or not _NAME.match(name):
        raise ConfigError(f"sweep.name = {name!r} must be 1-100 letters, digits, '.', '_' or '-'")
    desc = sweep.get("description", "")
    if not isinstance(desc, str):
        raise ConfigError(f"sweep.description must be a string, got {type_name(desc)}")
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
            raise ConfigError(f"{loc}.label must be a string, got {type_name(label)}")
        merged = {k: sweep[k] for k in AXES if k in sweep}
        merged.update({k: g[k] for k in AXES if k in g})
        st = dict(base_set)
        st.update(_set_table(loc, g) if g else {})
        axes = {}
        for a in AXES:
            a_loc = f"{loc}.{a}" if a in g else f"sweep.{a}"
            check, integer = CHECKS[a]
            if a not in merged:
                if a in ("models", "frequencies"):
                    raise ConfigError(f"{loc}: no {a} (set sweep.{a}" + (f" or {loc}.{a})" if g else ")"))
                axes[a] = {"loads": (0.0,), "twitch": (False,), "reflex_phase": ("product",)}.get(a, (None,))
                continue
            axes[a] = axis(a_loc, merged[a], check, integer=integer)
            if a in selections and a in g:  # an override selects among this grid's own values
                chosen = set(axis(f"override {a}", selections[a], check, integer=integer))
                axes[a] = tuple(v for v in axes[a] if v in chosen)
        if any(not axes[a] for a in SELECT_KEYS):
            continue  # the overrides select nothing of this grid
        params = []
        for pname in sorted(st):
            p_loc = f"{loc}.set.{pname}" if (g and pname in (g.get("set") or {})) else f"sweep.set.{pname}"
            params.append((pname, axis(p_loc, st[pname], param_check(pname), integer=BY_NAME[pname].integer)))
        grids.append(Grid(index=index, label=label, params=tuple(params), excitation=_excitation(loc, g, sweep), **axes))
    if not grids:
        sel = " ".join(f"{k}={v}" for k, v in selections.items())
        raise ConfigError(f"the overrides {sel} select no grid of the sweep (each grid sets its own models/frequencies)")
    return SweepConfig(name=name, path=path, source_sha256=sha, overrides=overrides, grids=tuple(grids),
                       output=output, description=desc, relations=_relations(sweep, path))
