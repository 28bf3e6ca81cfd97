"""A sweep of explicit parameter points (not a grid): the runs a sampler (Sobol, Morris) asks for.

A TOML grid is a product of axes; a sampling design is a list of points, each setting several
parameters at once.  :func:`point_runs` makes the runs of such a list, at each frequency and
load, with :func:`~musclepipe.pipeline.expand.make_run`, so each run keeps its content address
(the SHA-256 of its canonical resolved config): a point equal to a grid's run shares its files,
a re-run computes only what is missing, and :func:`~musclepipe.pipeline.execute.run_sweep` runs
them on the local pool or on Dask like any sweep.  :func:`points_config` is the
:class:`~musclepipe.pipeline.config.SweepConfig` the sweep's manifest and provenance name.
"""

from __future__ import annotations

import gc
from collections.abc import Iterable, Mapping

from musclepipe.pipeline.config import Output, SweepConfig
from musclepipe.pipeline.expand import Run, make_run

#: summary rows only: a sampling design asks for thousands of runs and reads one row of each
SUMMARIES_ONLY = Output(traces=False)


def point_runs(model: int, points: Iterable[Mapping[str, float]], frequencies: Iterable[int],
               loads: Iterable[float] = (0.0,), *, duration: float | None = None,
               output: Output = SUMMARIES_ONLY, substeps: int | None = None) -> list[Run]:
    """The runs of ``points`` (parameter name -> value) at every frequency and load, in the
    order point, frequency, load.  Equal points give the same run (and the same id) twice:
    the caller maps results back by id."""
    points, frequencies, loads = list(points), list(frequencies), list(loads)
    enabled = gc.isenabled()
    gc.disable()  # as in expand(): new objects without cycles
    try:
        return [make_run(model, f, load, duration, False, None, "product", substeps, overrides=dict(p),
                         output=output) for p in points for f in frequencies for load in loads]
    finally:
        if enabled:
            gc.enable()


def points_config(name: str, *, path: str | None = None, source_sha256: str | None = None,
                  description: str = "", output: Output = SUMMARIES_ONLY) -> SweepConfig:
    """The sweep config of a list of points: no grids (the runs come from :func:`point_runs`),
    the name, file and digest that the manifest ``DIR/sweeps/<name>.<digest>.json`` records."""
    return SweepConfig(name=name, path=path, source_sha256=source_sha256, overrides=(), grids=(),
                       output=output, description=description)


def unique_runs(runs: list[Run]) -> list[Run]:
    """``runs`` once each, first occurrence kept (a sweep runs each id once)."""
    seen: dict[str, Run] = {}
    for r in runs:
        seen.setdefault(r.run_id, r)
    return list(seen.values())
