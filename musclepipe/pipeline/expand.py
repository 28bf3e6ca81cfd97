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
        parts = [f"model={self.model}", f"f={self.frequency}Hz", f"load={self.load:g}N", f"T={self.duration:g}s"]
        if self.twitch:
            parts.append("twitch")
        if self.excitation is not None:
            parts.append("excitation=" + (f"{self.excitation.levels[0]:g}" if len(self.excitation.times) == 1
                                          else f"{len(self.excitation.times)} nodes"))
        if self.end != get_model(self.model).end.name.lower():
            parts.append(f"end={self.end}")
        if self.reflex_phase != "product":
            parts.append(f"reflex_phase={self.reflex_phase}")
        parts += [f"{k}={v:g}" for k, v in self.overrides]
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
    not 100,000 (13.6 s -> ~1 s: ``python benchmarks/bench_datapath.py``)."""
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


def expand_grid(grid, output: Output, relations: tuple | None = None):
    """The runs of one grid, in product order (models outermost, then frequencies, loads, ...)."""
    names = [name for name, _ in grid.params]
    for (model, freq, load, dur, twitch, end, phase, nsub, *pv) in itertools.product(
            grid.models, grid.frequencies, grid.loads, grid.duration, grid.twitch, grid.end,
            grid.reflex_phase, grid.substeps, *[vals for _, vals in grid.params]):
        yield make_run(model, freq, load, dur, twitch, end, phase, nsub, overrides=dict(zip(names, pv)),
                       output=output, relations=relations, excitation=grid.excitation)


#: Most runs a sweep may have unless the caller raises it (``--max-runs``): expanded, a run
#: holds ~1 kB in the sweeping process (a dry run's listing ~3.4 kB) and takes 10-100 us to
#: make, so 10^6 runs are 1-3 GB and 10-100 s before the first kernel call (docs/limits.md);
#: the thesis's sweeps have a few hundred runs, a fine 2-D sensitivity map 10^4-10^5.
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
    """Every run of the sweep, once each (a run named by several grids keeps its first place).

    The runs are counted first (:func:`check_run_count`): a sweep of more than ``max_runs``
    is refused before one is made.  The cyclic garbage collector is paused meanwhile: the runs
    are new objects without cycles, and its passes over a growing heap cost half the time of a
    100,000-run expansion."""
    check_run_count(config, max_runs)
    enabled = gc.isenabled()
    gc.disable()
    try:
        return _expand(config)
    finally:
        if enabled:
            gc.enable()


def _expand(config: SweepConfig) -> list[Run]:
    runs: dict[str, Run] = {}
    grids: dict[str, list[int]] = {}
    labels: dict[str, list[str]] = {}
    for g in config.grids:
        for r in expand_grid(g, config.output, config.relations):
            if r.run_id not in runs:
                runs[r.run_id] = r
                grids[r.run_id], labels[r.run_id] = [], []
            if g.index not in grids[r.run_id]:
                grids[r.run_id].append(g.index)
            if g.label and g.label not in labels[r.run_id]:
                labels[r.run_id].append(g.label)
    for i, r in runs.items():
        # set on runs made above and seen by no one else yet (dataclasses.replace: 40 us a run)
        object.__setattr__(r, "grids", tuple(grids[i]))
        object.__setattr__(r, "labels", tuple(labels[i]))
    return list(runs.values())
