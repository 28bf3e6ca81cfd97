"""How big a study may be: its runs counted from the config alone, refused before anything is
sampled when they exceed ``--max-runs`` or the memory budget (docs/sensitivity.md#bounded-work).

A design of N base samples holds N*(2D+2) points (Sobol with S2; N*(D+2) without), r
trajectories r*(D+1) (Morris); every point runs at every model, frequency and load.  The memory is
estimated from the runs: each made run (its id, config and parameter set) held
:data:`BYTES_PER_RUN` (tracemalloc of ``point_runs`` over the 2,304 runs of an 8-parameter study
of Models 1 and 9 at N = 32: 16.6 kB a run, rounded up for the sweep's own bookkeeping), plus the
design matrix.
"""

from __future__ import annotations

import os

from musclepipe.errors import InputError

#: the default of ``--max-runs``: a study beyond it is almost always a typo in ``samples``
MAX_RUNS = 500_000
#: bytes a study holds per run while it runs (see the module docstring)
BYTES_PER_RUN = 20_000
#: the largest base sample scipy's Sobol' generator gives (``scipy.stats.qmc.Sobol``, bits = 30)
SOBOL_MAX_POINTS = 2**30


def design_points(method: str, samples: int, dimensions: int, second_order: bool = True) -> int:
    """Points of a design, from its size alone (SALib's layouts)."""
    if method == "morris":
        return samples * (dimensions + 1)
    return samples * (2 * dimensions + 2 if second_order else dimensions + 2)


def memory_budget() -> float:
    """The default memory budget (bytes): half of this machine's physical memory."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2
    except (ValueError, OSError, AttributeError):  # no sysconf: 8 GB
        return 8e9


def check_size(cfg, max_runs: int | None = None, max_memory: float | None = None) -> int:
    """The study's run count, or one :class:`InputError` line naming the limit it exceeds and how
    to raise it.  max_runs: default :data:`MAX_RUNS`; max_memory: bytes, default
    :func:`memory_budget`."""
    max_runs = MAX_RUNS if max_runs is None else int(max_runs)
    d = len(cfg.parameters)
    points = design_points(cfg.method, cfg.samples, d, cfg.second_order)
    cases = len(cfg.models) * len(cfg.frequencies) * len(cfg.loads)
    runs = points * cases
    what = (f"{runs:,} runs ({cfg.method}, samples = {cfg.samples:,}, {d} parameters: {points:,} points, "
            f"x {cases} case{'s' if cases != 1 else ''})")
    if cfg.method == "sobol" and cfg.samples > SOBOL_MAX_POINTS:
        raise InputError(f"sensitivity.samples = {cfg.samples:,} is over the 2^30 points scipy's Sobol' "
                         f"sequence gives; lower it")
    if runs > max_runs:
        raise InputError(f"the study needs {what}, over --max-runs {max_runs:,}; lower sensitivity.samples, "
                         f"or raise it with --max-runs {runs}")
    budget = memory_budget() if max_memory is None else float(max_memory)
    need = runs * BYTES_PER_RUN + points * d * 8 * 2
    if need > budget:
        raise InputError(f"the study needs {what}, about {need / 1e9:.3g} GB while it runs, over the memory "
                         f"budget {budget / 1e9:.3g} GB ({'half this machine' if max_memory is None else '--max-memory'}); "
                         f"lower sensitivity.samples, or raise the budget with --max-memory GB")
    return runs
