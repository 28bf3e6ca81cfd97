"""The lanes' working array W: LANES runs side by side, row-major, LANES entries per row, rows
named in :data:`musclepipe.numerics.layout.ROW` (why this layout: :mod:`musclepipe.numerics.lanes`)."""

from __future__ import annotations

import numpy as np
from numba import njit

#: Runs advanced together: four AVX2 vectors of doubles per row, whose RK4 steps overlap in the
#: CPU's pipeline (a run alone, or the last runs of a batch, take only the lanes they fill).
LANES = 16


@njit("uint64(int64, int64)", cache=True, error_model="numpy", forceinline=True)
def at(row, j):
    """Index of lane j's entry of a row of W (unsigned: no wrap-around code).  One signature:
    numba would otherwise compile it once per constant row (a literal type each)."""
    return np.uint64(row * LANES + j)
