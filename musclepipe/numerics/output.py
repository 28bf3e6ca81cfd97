"""The lanes' output (:mod:`musclepipe.numerics.lanes`): a sample's kept columns of the lanes
into the output block, and the block's flush to each run's rows of ``out``.  Which column
comes from where is :data:`musclepipe.numerics.layout.COLUMNS`."""

from __future__ import annotations

import numpy as np
from numba import njit

from musclepipe.numerics.kernel import energy_of
from musclepipe.numerics.layout import ACTIVATION_ONLY, COL, NCOL, ROW, ROW_OF, SPINDLE_ONLY
from musclepipe.numerics.statecode import compile_source, lane_consts, mech_of
from musclepipe.numerics.working import at


@njit(cache=True, error_model="numpy", forceinline=True)
def gather(W, nl, col, B, row, parts):
    """Kernel column col (:data:`musclepipe.numerics.layout.COLUMNS`, SI units) of the nl lanes at
    this sample hit (state and held inputs as the sample left them, before the interval's
    steps) to row ``row`` of the output block B.  Only the kept columns are computed, each in
    its own loop over the lanes (nl = 1 as a constant for a run alone: the loop disappears).
    No calls and no loops but those over the lanes: either kept numba's reference counts of W
    and B in every column's code, which made the columns several times dearer.  So fl, whose lookup loops
    over its pieces, comes from the row ``flv`` that the sample loop fills."""
    src = ROW_OF[col]
    if (SPINDLE_ONLY[col] and not len(parts.spindle) > 0) or (ACTIVATION_ONLY[col] and not len(parts.activation) > 0):
        for j in range(nl):
            B[at(row, j)] = np.nan
    elif src >= 0:
        for j in range(nl):
            B[at(row, j)] = W[at(src, j)]
    elif col == COL.ce_length_m:
        for j in range(nl):
            B[at(row, j)] = W[at(ROW.x2, j)] - W[at(ROW.x1, j)]
    elif col == COL.se_force_N:
        for j in range(nl):
            B[at(row, j)] = W[at(ROW.c_kse, j)] * (W[at(ROW.x3, j)] - W[at(ROW.x2, j)] - W[at(ROW.c_se0, j)])
    elif col == COL.se_left_force_N:
        for j in range(nl):
            B[at(row, j)] = W[at(ROW.c_kse, j)] * (W[at(ROW.x1, j)] - W[at(ROW.c_se0, j)])
    elif col == COL.ce_force_N or col == COL.fl_factor:
        for j in range(nl):
            if len(parts.activation) > 0:  # as kernel._rhs
                fce = W[at(ROW.c_fmax, j)] * W[at(ROW.act, j)] * W[at(ROW.fvh, j)]
            else:
                hv = W[at(ROW.c_a1, j)] * W[at(ROW.e1, j)] - W[at(ROW.c_a2, j)] * W[at(ROW.e2, j)]
                fce = W[at(ROW.c_gain, j)] * hv * W[at(ROW.fvh, j)]
            flv = 1.0
            if len(parts.fl) > 0:
                flv = W[at(ROW.flv, j)]  # by the sample loop (musclepipe.numerics.lanes.run_lanes)
                fce *= flv
            B[at(row, j)] = fce if col == COL.ce_force_N else flv
    elif col == COL.dissipated_J:
        for j in range(nl):
            B[at(row, j)] = W[at(ROW.diss_pe, j)] + W[at(ROW.diss_pole, j)]
    else:  # stored_energy_change_J
        for j in range(nl):
            B[at(row, j)] = energy_of(mech_of(W, j), lane_consts(W, j), parts) - W[at(ROW.e0, j)]


@njit(cache=True, error_model="numpy")
def flush(B, n, flat, n_samples, b, lanes, k0, scale):
    """The block's first n samples, scaled, to out[b + lane, :, k0:k0 + n] (flat: out as one
    row, n_samples per out row).  B holds sample q's column ci of lane j at
    (q * ncols + ci) * LANES + j (at most KB_BYTES, in the cache while each lane's rows are
    written in order)."""
    ncols = scale.shape[0]
    for j in range(lanes):
        for ci in range(ncols):
            sc = scale[ci]
            row = np.uint64(((b + j) * ncols + ci) * n_samples + k0)
            for q in range(np.uint64(n)):
                flat[row + q] = B[at(q * ncols + ci, j)] * sc


#: Every kernel column of a run alone (lane 0) at this sample hit to row ``col`` of the output
#: block B (the caller copies the kept ones to the run's rows).  Written out per column of
#: :data:`musclepipe.numerics.layout.COLUMNS` with the column's number a constant, so that,
#: inlined, each is the few instructions of its own formula in :func:`gather` (a loop over the
#: kept columns tests every column's kind at every sample), and without a branch: code with
#: branches that takes arrays keeps their reference counts around it (atomic operations).
gather_alone = compile_source("gather_alone", "W, B, parts", [
    f"gather(W, 1, np.int64({col}), B, np.int64({col}), parts)" for col in range(NCOL)] + ["return"],
    {"gather": gather, "np": np})
