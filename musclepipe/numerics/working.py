"""The lanes' working array W: LANES runs side by side, row-major, LANES entries per row, rows
named in :data:`musclepipe.numerics.layout.ROW` (why this layout: :mod:`musclepipe.numerics.lanes`)."""

from __future__ import annotations

import numpy as np
from numba import njit

from musclepipe.numerics.layout import NFIX, Geometry

#: Runs advanced together: four AVX2 vectors of doubles per row, whose RK4 steps overlap in the
#: CPU's pipeline (a run alone, or the last runs of a batch, take only the lanes they fill).
LANES = 16


@njit("uint64(int64, int64)", cache=True, error_model="numpy", forceinline=True)
def at(row, j):
    """Index of lane j's entry of a row of W (unsigned: no wrap-around code).  One signature:
    numba would otherwise compile it once per constant row (a literal type each)."""
    return np.uint64(row * LANES + j)


@njit(cache=True, error_model="numpy")
def geometry(taps, tabs):
    """Where W's filter rings (2 x ``filter_taps`` rows after the named ones) and the fl/fv
    tables (``tabs``, :class:`musclepipe.numerics.tables.Tables`) lie: a
    :class:`~musclepipe.numerics.layout.Geometry`."""
    fl_stride = tabs.fl.shape[2]
    return Geometry(NFIX + 2 * taps, fl_stride, NFIX + 2 * taps + tabs.fl.shape[1] * fl_stride, tabs.fv.shape[2])


@njit(cache=True, error_model="numpy")
def working_length(taps, tabs):
    """Entries of W for ``filter_taps`` taps and the tables ``tabs``: what a caller that keeps
    a run's state between kernel calls allocates (:class:`~musclepipe.numerics.layout.Span`)."""
    geo = geometry(taps, tabs)
    return (geo.fv0 + tabs.fv.shape[1] * geo.fv_stride) * LANES
