"""Summary rows of many runs straight from the kernel's output, without a DataFrame per run.

:func:`summarize_batch` is ``[summarize(frame) for frame in simulate_batch(...)]`` at the cost
of the kernel: the same checks, grouping and kernel calls as
:func:`musclepipe.numerics.solve.simulate_batch`, and the rows of each kernel call's runs computed
together by :func:`musclepipe.numerics.summary.summarize_runs` from the arrays the kernel wrote
(numpy over the runs, not a Python call per run), so the rows are the same bits (``tests/test_batch_summary.py`` compares them on every model).

What it asks the kernel for (the columns :func:`~musclepipe.numerics.summary.summarize_runs`
reads, and how much of each):

* every sample of the SE force (saturation point, peak, build-up), the CE length (ending point,
  final length, the quick-release quantities) and the CE velocity (its peak); the Ia rate for
  the models with a reflex (mean and max); the total length when the run ends with a quick
  release (the release velocity);
* the last sample only of the work, dissipation and stored-energy columns (the energy residual),
  the stimulus count and, without a release, the total length: the kernel writes those once per
  run (``last_cols`` of :class:`musclepipe.numerics.layout.Output`) instead of every sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from musclepipe.model.catalogue import End
from musclepipe.model.protocols import ReflexPhase
from musclepipe.model.relations import Relations
from musclepipe.numerics import frames, kernel
from musclepipe.numerics.options import SimOptions, options_of
from musclepipe.numerics.solve import RunSpec, check_columns, diverged_message, kernel_calls, prepare_batch, run_attrs
from musclepipe.numerics.summary import ENERGY, summarize_runs

#: read at every sample (with the Ia rate for a reflex, the total length for a quick release)
FULL = ("ce_length_mm", "ce_velocity_cm_s", "se_force_N")
#: read at the last sample only
LAST = ("total_length_mm", "work_ce_J", "work_load_J", "dissipated_J", "stored_energy_change_J", "stimulus_count")


@dataclass(frozen=True)
class SummaryResult:
    spec: RunSpec
    row: dict | None  # None when the run failed
    error: str | None = None


def summary_columns(reflex: bool, release: bool, energy: bool = True) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(columns kept at every sample, columns kept at the last sample) for a model with or
    without a reflex, and a run with or without a quick release, in frame order; without
    ``energy``, not the energy residual's terms (:data:`~musclepipe.numerics.summary.ENERGY`,
    integrated in every RK4 step: their cost is in docs/performance.md)."""
    full = set(FULL) | ({"ia_rate_hz"} if reflex else set()) | ({"total_length_mm"} if release else set())
    return check_columns(full), check_columns(set(LAST) - full - (set() if energy else set(ENERGY)))


def summarize_batch(model, specs: Sequence[RunSpec], duration: float | None = None, *, twitch: bool = False,
                    end: End | None = None, reflex_phase: ReflexPhase = ReflexPhase.PRODUCT,
                    substeps: int | None = None, relations: Relations | str | None = None,
                    excitation: object = None, options: SimOptions | None = None,
                    energy: bool = True) -> list[SummaryResult]:
    """The summary row of each run (:func:`musclepipe.numerics.summary.summarize` of its frame,
    without ``run_id``), in the order of ``specs``.  Options, errors and failed runs as
    :func:`musclepipe.numerics.solve.simulate_batch` (a failed run: ``row=None`` and its error;
    the options' columns are not read: the summary's own are computed); only one kernel call's
    output is held at a time.  ``energy=False``: ``energy_residual`` is NaN, and the kernel does
    not integrate its work and dissipation terms (``[sweep.output] energy = false``)."""
    opts = options_of(options, duration=duration, twitch=twitch, end=end, reflex_phase=reflex_phase,
                      substeps=substeps, relations=relations, excitation=excitation)
    setup, specs, params = prepare_batch(model, specs, opts)
    substeps = opts.substeps
    full, last = summary_columns(setup.model.reflex, setup.protocol.end is End.HELD_THEN_FREE, energy)
    results: list[SummaryResult | None] = [None] * len(specs)
    for part, out, status, fail, nsub, tail in kernel_calls(setup, specs, params, substeps, full, last):
        ok = []
        for j, i in enumerate(part):
            if status[j] == kernel.STATUS_OK:
                ok.append(j)
            else:
                results[i] = SummaryResult(specs[i], None, diverged_message(setup, specs[i], float(fail[j]),
                                                                            int(nsub[j])))
        if not ok:
            continue
        rows = slice(0, len(part)) if len(ok) == len(part) else ok
        # (runs, samples) views of the kernel's output; the last-sample columns as (runs, 1)
        cols = {c: out[rows, k] for k, c in enumerate(full)}
        cols.update((c, tail[rows, k:k + 1]) for k, c in enumerate(last))
        t = frames.sample_clock(out.shape[2], params[part[0]]["filter_period"])
        metas = [run_attrs(setup, specs[part[j]], params[part[j]], int(nsub[j])) for j in ok]
        for j, row in zip(ok, summarize_runs(t, cols, metas)):
            results[part[j]] = SummaryResult(specs[part[j]], row)
    return results  # type: ignore[return-value]
