"""One run computed in slices of samples, for a run longer than memory.

:class:`SlicedRun` takes :func:`musclepipe.simulate`'s arguments and hands out the run's
samples a slice at a time (:meth:`SlicedRun.slices`): the kernel is resumed from the state the
slice before left (:class:`musclepipe.numerics.layout.Span`: the caller owns the working array and
the filter-ring cursor), so the samples are those of the whole run in one call, bit for bit,
wherever the cuts fall (inside a stimulus train, at Model 9's release, at the hard stop;
``tests/test_stream.py``).  Only one slice is held at a time: memory is bounded by the slice,
not by the duration.  :class:`StreamPoints` reads the summary quantities that ``musclepipe run``
prints (§5.1) off the slices as they pass.
"""

from __future__ import annotations

import math
from typing import Iterator

import numpy as np
import pandas as pd

from musclepipe.errors import SimulationDiverged
from musclepipe.model.protocols import ReflexPhase
from musclepipe.numerics import kernel, limits
from musclepipe.numerics.options import SimOptions, options_of
from musclepipe.numerics.quantities import WINDOW_S, ending_point, hold_end, saturation_point
from musclepipe.numerics.solve import (
    call_kernel,
    diverged_message,
    kernel_inputs,
    new_span,
    prepare_single,
    run_attrs,
)

#: Bytes of samples in one slice (all its kept columns and the sample times; 52,428 samples of
#: all 19 columns).  A streamed ``musclepipe run -m 1 -f 100 -T 100`` (201 MB held whole) peaked
#: 10 MB above a 0.5-s run's VmHWM with these, 28 MB with 24 MB slices, 4 MB with 4 MB ones
#: (the slice, its time and count columns, a row group's compressed pages).
SLICE_BYTES = 8 << 20


class SlicedRun:
    """One run of :func:`musclepipe.simulate` (same arguments, or ``options=``
    :class:`~musclepipe.numerics.options.SimOptions`; same checks), computed in slices."""

    def __init__(self, model, frequency, load=0.0, duration=None, overrides=None, *, twitch=False, end=None,
                 reflex_phase=ReflexPhase.PRODUCT, substeps=None, columns=None, relations=None, excitation=None,
                 options: SimOptions | None = None) -> None:
        self.options = options_of(options, duration=duration, twitch=twitch, end=end, reflex_phase=reflex_phase,
                                  substeps=substeps, columns=columns, relations=relations, excitation=excitation)
        self.setup, self.spec, self.parameters, self.n_samples = prepare_single(model, frequency, load, overrides,
                                                                                self.options)
        self.columns = self.options.columns
        self.dt = float(self.parameters["filter_period"])
        self._args, nsub = kernel_inputs(self.setup, [self.spec], [self.parameters], self.options.substeps,
                                         self.n_samples, self.columns)
        self.substeps = int(nsub[0])

    @property
    def attrs(self) -> dict:
        """What ``simulate`` puts in ``df.attrs["musclepipe"]`` for this run."""
        return run_attrs(self.setup, self.spec, self.parameters, self.substeps)

    def _needs(self, n_samples: float) -> float:
        return limits.needed_bytes(len(self.columns), n_samples, self.parameters["filter_taps"])

    def in_memory_bytes(self) -> float:
        """What the run needs held whole (:func:`musclepipe.numerics.limits.needed_bytes`)."""
        return self._needs(self.n_samples)

    def check_held_whole(self, hint: str) -> None:
        """Refuse (InputError, with ``hint``) the run held whole past the memory budget, as
        :func:`musclepipe.simulate` does."""
        limits.check_memory(f"duration {self.setup.duration:g} s", len(self.columns), self.n_samples,
                            self.parameters["filter_taps"], hint=hint)

    def slice_samples(self, slice_samples: int | None = None) -> int:
        """Samples per slice: ``slice_samples``, else :data:`SLICE_BYTES` worth or, under a
        budget smaller than that, as many as fit; checked against the memory budget (an
        InputError when even one slice does not fit)."""
        if slice_samples is None:
            slice_samples = max(1, SLICE_BYTES // (8 * (len(self.columns) + 1)))
            if not limits.fits(self._needs(slice_samples)):
                per_sample = self._needs(1) - self._needs(0)
                slice_samples = max(1, int((limits.memory_budget() - self._needs(0)) // per_sample))
        size = max(1, min(int(slice_samples), self.n_samples))
        limits.check_memory(f"a slice of {size} samples", len(self.columns), size,
                            self.parameters["filter_taps"], hint="raise the budget")
        return size

    def slices(self, slice_samples: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """(k_begin, rows) per slice, in order: rows (len(columns), m) are samples k_begin ..
        k_begin + m - 1 of the kept columns, in the frame's units, valid until the next slice
        is asked for (one buffer serves every slice).  Raises :class:`SimulationDiverged` at the
        slice in which the run diverged, with :func:`musclepipe.simulate`'s message."""
        size = self.slice_samples(slice_samples)
        ncols = len(self.columns)
        buf = np.empty(ncols * size)
        span = new_span(self._args, 0, 0)
        for k0 in range(0, self.n_samples, size):
            k1 = min(self.n_samples, k0 + size)
            out = buf[:ncols * (k1 - k0)].reshape(1, ncols, k1 - k0)
            output = self._args[5]._replace(out=out)
            call_kernel((*self._args[:5], output), span._replace(k_begin=k0, k_end=k1))
            if output.status[0] != kernel.STATUS_OK:
                t = float(output.fail_time[0])
                raise SimulationDiverged(diverged_message(self.setup, self.spec, t, self.substeps), t)
            yield k0, out[0]


class StreamPoints:
    """The quantities ``musclepipe run`` prints, read off a run's slices as they pass, equal to
    those of the whole frame (tested): the saturation and ending points (§5.1; the steady window
    lies at the end of the run, or of the hold for a quick release, so its samples are known
    before the run starts and are the only ones kept), the largest SE force and the last sample.

    The points are :func:`~musclepipe.numerics.quantities.saturation_point` and
    :func:`~musclepipe.numerics.quantities.ending_point` of a frame of the kept samples (with
    the run's attrs): the steady window of those samples is the whole run's, since they reach a
    few samples past both ends of it (or to the run's first or last sample)."""

    def __init__(self, run: SlicedRun) -> None:
        self.columns = run.columns
        self.attrs = run.attrs
        self.dt = run.dt
        n = run.n_samples
        end = hold_end(self.attrs)
        end_k = (n - 1) if end is None else end / self.dt
        margin = 4  # samples beyond each end of the window: rounding of k * dt cannot move it that far
        lo = math.floor(end_k - WINDOW_S / self.dt) - margin if math.isfinite(end_k) else 0
        hi = math.ceil(end_k) + margin + 1 if math.isfinite(end_k) else n
        self.lo, self.hi = min(max(0, lo), n), min(max(0, hi), n)
        self._window = {c: np.empty(self.hi - self.lo) for c in ("se_force_N", "ce_length_mm") if c in self.columns}
        self.peak_se_force_N = math.nan if "se_force_N" not in self.columns else -math.inf
        self.last: dict[str, float] = {}
        self.n_samples = 0

    def add(self, k0: int, rows: np.ndarray) -> None:
        """Slice ``rows`` (len(columns), m) of samples k0 .. k0 + m - 1."""
        m = rows.shape[1]
        a, b = max(self.lo, k0), min(self.hi, k0 + m)
        for i, c in enumerate(self.columns):
            if c in self._window and a < b:
                self._window[c][a - self.lo:b - self.lo] = rows[i, a - k0:b - k0]
            if c == "se_force_N":  # np.maximum: a NaN stays NaN, as np.max of the whole column
                self.peak_se_force_N = float(np.maximum(self.peak_se_force_N, np.max(rows[i])))
        self.last = {c: int(rows[i, -1]) if c == "stimulus_count" else float(rows[i, -1])  # as in the frame
                     for i, c in enumerate(self.columns)}
        self.n_samples = k0 + m

    def _frame(self) -> pd.DataFrame:
        t = np.arange(self.lo, self.hi, dtype=np.float64) * self.dt  # the frame's k * dt, exactly
        df = pd.DataFrame({"time_s": t, **self._window})
        df.attrs["musclepipe"] = self.attrs
        return df

    def saturation_point(self) -> float:
        """The whole frame's :func:`~musclepipe.numerics.quantities.saturation_point`; NaN when
        ``se_force_N`` is not kept (the frame's raises: a file is written by then)."""
        return saturation_point(self._frame()) if "se_force_N" in self._window else math.nan

    def ending_point(self) -> float:
        """Likewise :func:`~musclepipe.numerics.quantities.ending_point` (NaN without ``ce_length_mm``)."""
        return ending_point(self._frame()) if "ce_length_mm" in self._window else math.nan
