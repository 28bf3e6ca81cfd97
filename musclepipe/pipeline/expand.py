"""A :class:`SweepConfig` -> the list of runs it describes, each with its content-addressed id.

A run's id is the SHA-256 (first 16 hex digits) of its canonical resolved config: model,
frequency, load, duration (the thesis default filled in), protocol (end condition filled in
from the model, stimulation, reflex-phase form), RK4 substeps (the automatic value filled in),
every resolved parameter (thesis values with the overrides applied), the digest of the fv/fl
tables where they are not the thesis's (``sweep.relations``), the output options and
:data:`musclepipe.SIMULATOR_VERSION`, serialised as JSON with sorted keys.  So two configs
that mean the same run (an override equal to the thesis value, an explicit default) share an
id and a cached file, whatever their key order, process or machine.
"""

from __future__ import annotations

import functools
import gc
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field

from musclepipe.model.catalogue import End, get_model
from musclepipe.model.parameters import addressed, resolve
from musclepipe.model.protocols import Excitation, ReflexPhase
from musclepipe.numerics.steps import auto_substeps, fine_window
from musclepipe.numerics.version import SIMULATOR_VERSION
from musclepipe.pipeline.config import Output, SweepConfig, unpack_relations
from musclepipe.pipeline.errors import ConfigError


@dataclass(frozen=True)
class Run:
    run_id: str
    model: int
    frequency: int
    load: float
    duration: float
    twitch: bool
    end: str  # End name, lower case
    reflex_phase: str  # ReflexPhase name, lower case
    substeps: int
    overrides: tuple[tuple[str, float], ...]  # the config's parameter settings for this run
    output: Output
    fine_window: int
    filter_period: float
    config: dict = field(compare=False, repr=False)  # the canonical resolved config (hashed)
    grids: tuple[int, ...] = ()  # grids of the sweep that name this run
    labels: tuple[str, ...] = ()
    relations: tuple | None = field(default=None, compare=False, repr=False)  # config.pack_relations
    excitation: Excitation | None = None  # None: the thesis's twitch train

    @property
    def relpath(self) -> str:
        return f"model={self.model}/frequency={self.frequency}/{self.run_id}.parquet"

    def group_key(self) -> tuple:
        """Runs with equal keys can share one kernel call without changing a single bit."""
        return (self.model, self.duration, self.twitch, self.end, self.reflex_phase, self.substeps,
                self.fine_window, self.filter_period, self.output, self.config.get("relations"), self.excitation)

    def describe(self) -> str:
        return describe_run(self.model, self.frequency, self.load, self.duration, self.twitch, self.end,
                            self.reflex_phase, self.overrides, self.excitation)


def describe_run(model, frequency, load, duration, twitch, end, reflex_phase, overrides, excitation=None) -> str:
    """``model=4 f=100Hz load=0N T=2s se_stiffness=1500``: what a run is, in one line."""
    return (f"model={model} f={frequency}Hz load={load:g}N "
            f"{_describe_tail(model, duration, twitch, end, reflex_phase, overrides, excitation)}")


@functools.lru_cache(maxsize=4096)
def _describe_tail(model, duration, twitch, end, reflex_phase, overrides, excitation=None) -> str:
    parts = [f"T={duration:g}s"]
    if twitch:
        parts.append("twitch")
    if excitation is not None:
        parts.append("excitation=" + (f"{excitation.levels[0]:g}" if len(excitation.times) == 1
                                      else f"{len(excitation.times)} nodes"))
    if end != get_model(model).end.name.lower():
        parts.append(f"end={end}")
    if reflex_phase != "product":
        parts.append(f"reflex_phase={reflex_phase}")
    parts += [f"{k}={v:g}" for k, v in overrides]
    return " ".join(parts)


def canonical_json(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def run_id_of(config: dict) -> str:
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()[:16]


#: stand-ins for the two values that vary fastest on a grid (frequency, load), replaced in the
#: template's canonical JSON by the values' own JSON text (``repr``, as ``json`` writes them)
_FREQ, _LOAD = "\x01frequency\x01", "\x01load\x01"


@functools.lru_cache(maxsize=4096)
def _template(model: int, duration: float | None, twitch: bool, end: str | None, reflex_phase: str,
              substeps: int | None, overrides: tuple[tuple[str, float], ...], output: Output,
              relations: tuple | None, version: str, excitation: Excitation | None = None):
    """Everything of a run but its frequency and load, computed once per parameter set: a
    100,000-run grid resolves its parameters and serialises its config a handful of times,
    not 100,000 (``python benchmarks/bench_datapath.py``)."""
    m = get_model(model)
    params = resolve(dict(overrides), excitation is not None)
    dur = float(m.duration_s if duration is None else duration) + 0.0
    end_name = (m.end if end is None else End[end.upper()]).name.lower()
    phase = ReflexPhase[reflex_phase.upper()].name.lower()
    nsub = auto_substeps(params) if substeps is None else int(substeps)
    config = {
        "model": m.number,
        "frequency_hz": _FREQ,
        "load_N": _LOAD,
        "duration_s": dur,
        "protocol": {"end": end_name, "stimulation": "single_twitch" if twitch else "tetanus",
                     "reflex_phase": phase},
        "substeps": nsub,
        "parameters": {k: float(v) + 0.0 for k, v in addressed(params).items()},  # options at 1: no key
        "output": output.canonical(),
        "simulator_version": version,
    }
    if excitation is not None:  # the twitch train: no key, so the thesis's run ids stay as they were
        config["excitation"] = excitation.metadata()
    if relations is not None:  # thesis tables: no key, so the thesis's run ids stay as they were
        config["relations"] = unpack_relations(relations).digest
    text = canonical_json(config)
    head, rest = text.split(json.dumps(_FREQ))
    mid, tail = rest.split(json.dumps(_LOAD))
    return config, (head, mid, tail), dur, end_name, phase, nsub, fine_window(params), float(params["filter_period"])


def make_run(model: int, frequency: int, load: float, duration: float | None, twitch: bool,
             end: str | None, reflex_phase: str, substeps: int | None,
             overrides: dict[str, float], output: Output, relations: tuple | None = None,
             excitation: Excitation | None = None) -> Run:
    ov = tuple(sorted((k, float(v)) for k, v in overrides.items()))
    base, (head, mid, tail), dur, end_name, phase, nsub, fine, period = _template(
        int(model), duration, bool(twitch), end, reflex_phase, substeps, ov, output, relations, SIMULATOR_VERSION,
        excitation)
    frequency, load = int(frequency), float(load) + 0.0
    config = dict(base, frequency_hz=frequency, load_N=load)  # the nested dicts are shared, never changed
    # == canonical_json(config): json writes ints and finite floats as their repr
    if not math.isfinite(load):
        canonical_json(config)  # raises, as before
    run_id = hashlib.sha256(f"{head}{frequency!r}{mid}{load!r}{tail}".encode()).hexdigest()[:16]
    return Run(run_id=run_id, model=base["model"], frequency=frequency, load=load, duration=dur, twitch=bool(twitch),
               end=end_name, reflex_phase=phase, substeps=nsub, overrides=ov, output=output, fine_window=fine,
               filter_period=period, config=config, relations=relations, excitation=excitation)


def grid_rows(grid, output: Output, relations: tuple | None = None):
    """What a sweep's record and survey need of each run of one grid, in :func:`expand_grid`'s
    order, without making the runs: (run_id, model, frequency, describe).  The id is
    :func:`make_run`'s, from the same template, at a fraction of the cost of making the runs."""
    names = [name for name, _ in grid.params]
    order = sorted(range(len(names)), key=names.__getitem__)
    for (model, freq, load, dur, twitch, end, phase, nsub, *pv) in itertools.product(
            grid.models, grid.frequencies, grid.loads, grid.duration, grid.twitch, grid.end,
            grid.reflex_phase, grid.substeps, *[vals for _, vals in grid.params]):
        ov = tuple((names[i], float(pv[i])) for i in order)
        base, (head, mid, tail), dur_s, end_name, phase_name, *_ = _template(
            int(model), dur, bool(twitch), end, phase, nsub, ov, output, relations, SIMULATOR_VERSION,
            grid.excitation)
        frequency, load = int(freq), float(load) + 0.0
        run_id = hashlib.sha256(f"{head}{frequency!r}{mid}{load!r}{tail}".encode()).hexdigest()[:16]
        yield (run_id, base["model"], frequency,
               describe_run(base["model"], frequency, load, dur_s, bool(twitch), end_name, phase_name, ov,
                            grid.excitation))


def expand_grid(grid, output: Output, relations: tuple | None = None):
    """The runs of one grid, in product order (models outermost, then frequencies, loads, ...)."""
    names = [name for name, _ in grid.params]
    for (model, freq, load, dur, twitch, end, phase, nsub, *pv) in itertools.product(
            grid.models, grid.frequencies, grid.loads, grid.duration, grid.twitch, grid.end,
            grid.reflex_phase, grid.substeps, *[vals for _, vals in grid.params]):
        yield make_run(model, freq, load, dur, twitch, end, phase, nsub, overrides=dict(zip(names, pv)),
                       output=output, relations=relations, excitation=grid.excitation)


#: Most runs a sweep may have unless the caller raises it (``--max-runs``): a sweep holds ~17
#: bytes a run (:mod:`.plan`; a list from :func:`expand` ~1 kB a run), but each run costs the
#: driver ~16 us of CPU and the disk ~80 bytes, so a grid past 10^6 runs is more often a typo
#: than a plan (docs/limits.md); the thesis's sweeps have a few hundred runs, a fine 2-D
#: sensitivity map 10^4-10^5.
MAX_RUNS = 1_000_000


def count_runs(config: SweepConfig) -> int:
    """The sweep's runs, counted from its axes (each grid's product of axis lengths, overrides
    applied), without making one: at least :func:`expand`'s length (grids may share runs)."""
    return sum(g.size for g in config.grids)


def check_run_count(config: SweepConfig, max_runs: int = MAX_RUNS) -> int:
    """:func:`count_runs`, or a one-line :class:`ConfigError` (naming the axes) above ``max_runs``."""
    n = count_runs(config)
    if n > max_runs:
        big = max(config.grids, key=lambda g: g.size)
        axes = " x ".join(f"{name} {len(v):,}" for name, v in big.axes() if len(v) > 1) or "1"
        where = f"{config.path}: " if config.path else ""
        grid = f"; its largest grid: {axes}" if len(config.grids) > 1 else f" ({axes})"
        raise ConfigError(f"{where}sweep {config.name} has {n:,} runs{grid}: more than the limit of {max_runs:,} "
                          f"(--max-runs {n} raises it; docs/limits.md)")
    return n


def expand(config: SweepConfig, max_runs: int = MAX_RUNS) -> list[Run]:
    """Every run of the sweep, once each (a run named by several grids keeps its first place),
    as one list: :func:`iter_blocks` joined.  A sweep itself never holds this list
    (:class:`musclepipe.pipeline.plan.Plan`); it is for callers that want the runs in hand.

    The runs are counted first (:func:`check_run_count`): a sweep of more than ``max_runs``
    is refused before one is made."""
    check_run_count(config, max_runs)
    return [r for block in iter_blocks(config) for r in block]


def _no_gc(blocks):
    """The cyclic garbage collector paused while ``blocks`` makes runs: they are new objects
    without cycles, and its passes over a growing heap cost half the time of a 100,000-run
    expansion."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield from blocks
    finally:
        if enabled:
            gc.enable()


def iter_blocks(config: SweepConfig, block: int = 4096):
    """The runs of the sweep in :func:`expand`'s order, ``block`` at a time (lists), each once,
    with ``grids`` and ``labels`` set: a sweep of any size is made without holding it.

    One grid names each of its runs once (its axes hold distinct canonical values, and a run's
    id hashes every one of them).  Several grids may share runs: their ids are computed first
    (:func:`_first_places`, 8 bytes a run), so a shared run keeps its first place and names
    every grid that has it."""
    yield from _no_gc(_blocks(config, block))


def _blocks(config: SweepConfig, block: int, rows: bool = False):
    """Runs (or, with ``rows``, :func:`grid_rows`' tuples plus the labels) in blocks."""
    keep, shared = _first_places(config) if len(config.grids) > 1 else (None, {})
    buf: list = []
    pos = 0
    for g in config.grids:
        own = ((g.index,), (g.label,) if g.label else ())
        for r in (grid_rows if rows else expand_grid)(g, config.output, config.relations):
            if keep is None or keep[pos]:
                if rows:
                    buf.append((*r, shared.get(r[0], own)[1]))
                else:
                    grids, labels = shared.get(r.run_id, own)
                    # set on runs made here and seen by no one else yet (dataclasses.replace would copy each run)
                    object.__setattr__(r, "grids", grids)
                    object.__setattr__(r, "labels", labels)
                    buf.append(r)
                if len(buf) == block:
                    yield buf
                    buf = []
            pos += 1
    if buf:
        yield buf


def iter_row_blocks(config: SweepConfig, block: int = 4096):
    """:func:`iter_blocks`, as (run_id, model, frequency, describe, labels) tuples, not runs."""
    yield from _no_gc(_blocks(config, block, rows=True))


_FIRST: dict[int, tuple] = {}


def _first_places(config: SweepConfig):
    """For a config of several grids: which positions (over its grids' runs in order) are a
    run's first, and, for the runs named by more than one grid, every grid and label naming
    them.  The ids are kept as 8-byte integers, so a 10^7-run config costs ~100 MB here."""
    import numpy as np

    hit = _FIRST.get(id(config))
    if hit is not None and hit[0] is config:
        return hit[1]
    parts, where = [], []
    for g in config.grids:
        ids = [int(r[0], 16) for r in _no_gc(grid_rows(g, config.output, config.relations))]
        parts.append(np.array(ids, dtype=np.uint64))
        where.append(np.full(len(ids), g.index, dtype=np.int32))
    ids = np.concatenate(parts)
    grid_of = np.concatenate(where)
    uniq, first, counts = np.unique(ids, return_index=True, return_counts=True)
    keep = np.zeros(len(ids), dtype=bool)
    keep[first] = True
    shared = {}
    label_of = {g.index: g.label for g in config.grids}
    for v in uniq[counts > 1]:
        gs = tuple(dict.fromkeys(grid_of[ids == v].tolist()))
        labels = tuple(dict.fromkeys(label_of[i] for i in gs if label_of[i]))
        shared[f"{int(v):016x}"] = (gs, labels)
    _FIRST.clear()
    _FIRST[id(config)] = (config, (keep, shared))
    return keep, shared


def unique_count(config: SweepConfig) -> int:
    """The number of distinct runs of the sweep (:func:`count_runs` less the runs shared by grids)."""
    if len(config.grids) <= 1:
        return count_runs(config)
    return int(_first_places(config)[0].sum())
