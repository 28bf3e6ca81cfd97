"""Where the analysis stages get their runs: the sweep datasets that configs describe.

No analysis module simulates (``tests/test_analysis_layer.py`` checks it).  A stage names the
run it wants as ``simulate`` would (model, frequency, load, duration, overrides, protocol);
:class:`RunSource` computes that run's content-addressed id (:func:`~musclepipe.pipeline.expand.make_run`,
full traces: every 1e-4 s sample, float64), checks that one of its configs describes it, and
loads it from the data directory (:func:`~musclepipe.pipeline.store.load_run`).  The samples are
the bits ``simulate`` gives for the same spec (the sweep runs the same kernel), so every number
is what fresh runs give.  A run that no config holds, or that is not swept yet, is a one-line
:class:`~musclepipe.errors.InputError` naming the config to add it to or to sweep.

    src = RunSource("data", [THESIS_CONFIG])       # or any config files: RunSource("d", ["my.toml"])
    df = src.frame(1, 100, overrides={"pe_damping": 0.0})
"""

from __future__ import annotations

import functools
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping

from musclepipe.errors import InputError
from musclepipe.pipeline import Output, expand, load_config, load_run, make_run
from musclepipe.pipeline.shipped import resolve

#: The configs of ``musclepipe reproduce``: shipped names (:mod:`musclepipe.pipeline.shipped`), so
#: that an installed package finds them without a checkout (in one, they are ``configs/NAME.toml``).
THESIS_CONFIG = "thesis"
QUICK_RELEASE_CONFIG = "quick-release"
FIGURES_CONFIG = "figures"
#: The data directory of ``make reproduce``.
DEFAULT_DATA = Path("data")

#: Frames kept in memory per source (a 2-s run is ~3.5 MB); the claims read Model 1 at 100 Hz
#: five times, the quick-release analysis keeps its own runs.
CACHED_FRAMES = 48


def _pairs(overrides) -> tuple[tuple[str, float], ...]:
    items = overrides.items() if isinstance(overrides, Mapping) else (overrides or ())
    return tuple(sorted((str(k), float(v)) for k, v in items))


class RunSource:
    """Runs of the data directory ``data_dir`` that the sweep configs ``config_paths`` describe."""

    def __init__(self, data_dir: str | Path, config_paths: Iterable[str | Path]):
        self.data = Path(data_dir)
        self.configs = tuple(str(p) for p in config_paths)  # files or shipped names (load_config)
        self._frames: OrderedDict = OrderedDict()

    def __repr__(self) -> str:
        return f"RunSource({str(self.data)!r}, {[str(c) for c in self.configs]})"

    @functools.cached_property
    def index(self) -> dict:
        """run_id -> (config path, Run) over the configs' expansions (the first config naming a run)."""
        out: dict = {}
        for path in self.configs:  # a shipped name read quietly: the stage's default, not typed
            for run in expand(load_config(resolve(path, quiet=True))):
                out.setdefault(run.run_id, (path, run))
        return out

    def spec(self, model: int, frequency: int, load: float = 0.0, *, duration: float | None = None,
             overrides=None, twitch: bool = False, reflex_phase: str = "product", end: str | None = None):
        """The :class:`~musclepipe.pipeline.expand.Run` that ``simulate(model, frequency, load, duration,
        overrides, twitch=..., reflex_phase=..., end=...)`` is, with every sample kept."""
        return make_run(model=model, frequency=frequency, load=load, duration=duration, twitch=twitch, end=end,
                        reflex_phase=str(getattr(reflex_phase, "name", reflex_phase)), substeps=None,
                        overrides=dict(_pairs(overrides)), output=Output())

    def frame(self, model: int, frequency: int, load: float = 0.0, **kw):
        """The run's DataFrame as ``load_run`` gives it (``simulate``'s columns, bit for bit, and its
        ``attrs["musclepipe"]``, plus ``run_id`` and ``load_N``).  Keyword arguments as :meth:`spec`.
        The frame is shared between callers (cached): do not modify it."""
        run = self.spec(model, frequency, load, **kw)
        if run.run_id in self._frames:
            self._frames.move_to_end(run.run_id)
            return self._frames[run.run_id]
        if run.run_id not in self.index:
            names = ", ".join(str(c) for c in self.configs)
            raise InputError(f"run {run.describe()} ({run.run_id}) is in none of {names}: add it to one and sweep it")
        try:
            df = load_run(self.data, run.run_id)
        except KeyError:
            raise InputError(f"run {run.describe()} ({run.run_id}) is not in {str(self.data)!r}: run "
                             f"`musclepipe sweep {self.index[run.run_id][0]} --data {self.data}` first") from None
        self._frames[run.run_id] = df
        while len(self._frames) > CACHED_FRAMES:
            self._frames.popitem(last=False)
        return df

    def parameter_values(self, name: str, model: int, frequency: int) -> tuple[float, ...]:
        """The values the configs set for parameter ``name`` on runs of ``model`` at ``frequency``
        (sorted, each once): what a protocol defined in a config reads back (the quick release's
        hold length)."""
        return tuple(sorted({v for _, r in self.index.values() if r.model == model and r.frequency == frequency
                             for k, v in r.overrides if k == name}))


def as_source(source: "RunSource | str | Path | None", configs: Iterable[str | Path]) -> RunSource:
    """``source`` itself, or a :class:`RunSource` over the data directory ``source`` (default
    :data:`DEFAULT_DATA`) and ``configs``: the analysis functions take either."""
    if isinstance(source, RunSource):
        return source
    return RunSource(DEFAULT_DATA if source is None else source, configs)


@dataclass(frozen=True)
class Trace:
    """One line of a figure: the run ``simulate(model, frequency, load, duration, overrides,
    twitch=...)`` is, and its legend label."""
    model: int
    frequency: int
    load: float = 0.0
    label: str = ""
    overrides: tuple = ()
    duration: float | None = None
    twitch: bool = False


def trace_frame(tr: Trace, source: RunSource):
    """The run a trace draws, from ``source``: the figure and its caption read the same frame."""
    return source.frame(tr.model, tr.frequency, tr.load, duration=tr.duration, overrides=tr.overrides,
                        twitch=tr.twitch)
