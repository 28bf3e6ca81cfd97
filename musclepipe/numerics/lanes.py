"""The kernel's driver: runs of one model advanced over the sample hits LANES at a time, so that
the CPU's vector units carry several runs at once.  Every run, in a batch or alone
(:func:`musclepipe.simulate` is a batch of one), goes through :func:`run_lanes`.

Semantics (SPEC §4, :mod:`musclepipe.numerics.kernel`): at each sample hit the CE velocity (and the
spindle SE velocity) enters its moving-average filter, fv and the Ia rate are evaluated and
held, a stimulus on the hit resets the twitch, the sample is recorded; then the mechanics is
integrated over the interval with RK4, split exactly at a stimulus or the release inside it.

Layout, and why (each point found with ``perf`` and LLVM's vectoriser remarks on the compiled
code; see the README's Speed section):

* Everything a run needs in the loops (state, twitch exponentials, the constants tuple of
  :func:`musclepipe.numerics.kernel._consts`, held inputs, the filter rings) lives in one local
  1-D array ``W``, row-major with LANES entries per row: ``W[at(row, j)]`` is lane j's entry of
  a row.  Every access is then the same base pointer plus a constant row offset plus j, so
  LLVM sees that rows never overlap and vectorises the loops over the lanes without run-time
  alias checks.  The index is unsigned, which drops numba's negative-index wrap-around code
  (with it LLVM left most of the per-sample loops scalar).
* Every loop over the lanes is a loop with no branch the vectoriser cannot turn into a select:
  conditional values are computed from values loaded unconditionally (a load inside only one
  arm of a conditional cannot be speculated and kept the loop scalar).
* The RK4 step loop: a lane that takes fewer steps in an interval (each lane takes the finer
  steps of :func:`musclepipe.numerics.solve.fine_window` after its own stimuli) runs the extra steps
  with h = 0, which changes no state (every increment is 0 * finite).  fl uses a held node
  pair (:func:`musclepipe.numerics.kernel.fl_segment`), which gives the same number as the full lookup
  while the CE length stays between those nodes; a lane whose CE length left them during the
  interval is put back, redone with the full lookup and given the pair of its new length
  (:func:`_exact_interval`).  The full lookup is a chain of selects in each of the four
  stages, dearer than the rest of a stage.  fv is held the same way across samples (:func:`_fv_held`, :func:`_fv_pick`).
* The sample's outputs go, for a run alone, straight to its rows; for a block, through a small
  output block (some samples of the kept columns) that is flushed to each run's rows.
* An interval in which a lane has a stimulus or its release *inside* it (not on a sample hit)
  is done for that lane alone by the scalar event loop :func:`_event_interval`.
* So every lane performs exactly the operations of a run alone, in the same order: a run's
  numbers do not depend on its neighbours (tested bit for bit).

The runs of one call share ``filter_period`` and ``filter_taps`` (one sample clock, one filter
slot); :func:`musclepipe.numerics.solve.simulate_batch` groups them so.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from musclepipe.model.relations import FV_MAX_NODES
from musclepipe.numerics.kernel import (
    _SNAP,
    C_A1,
    C_A2,
    C_GAIN,
    C_ILO,
    D_HS,
    D_HSF,
    D_Q1,
    D_Q1F,
    D_Q2,
    D_Q2F,
    DT,
    END_FREE,
    END_HELD,
    KP,
    KPE,
    KSE,
    KSS,
    LP0,
    LS0,
    ML,
    MM,
    OFF,
    ON,
    PE0,
    RLG,
    RMR,
    RREF,
    RVE,
    RVG,
    SE0,
    STATUS_DIVERGED,
    STATUS_OK,
    T1,
    T2,
    TAPS,
    TREL,
    _consts,
    _energy_of,
    _fl,
    _spindle,
    fl_segment,
    prologue,
    rk4_step,
)

#: Runs advanced together: four AVX2 vectors of doubles per row, whose RK4 steps overlap in the
#: CPU's pipeline (a run alone, or the last runs of a batch, take only the lanes they fill).
LANES = 16
#: The output block: samples of the kept columns buffered before a flush to each lane's rows.
#: A flush writes one segment of every lane's row of every kept column, and each segment costs
#: a fixed overhead beside its bytes, so the segments grow with the number of rows (KB_PER_COLUMN
#: samples per kept column, at least 32), while the block stays within KB_BYTES (in the L2
#: cache).  A/B runs of the 96-load Model-4 batch against 32 samples per flush
#: (benchmarks/ab_revisions.py): 8 columns 1.18-1.30x faster, all 19 1.39-1.47x, 2 unchanged.
KB_PER_COLUMN = 32
KB_BYTES = 512 << 10

NC = 29  # length of the constants tuple of kernel._consts
# --- rows of W -----------------------------------------------------------------------------
(X1, V1, X2, V2, X3, V3, LP, WCE, WLD, DPE, DPO, E1, E2) = range(13)  # the integrated state
C0 = 13  # the constants tuple, NC rows
(MMr, MLr, KSEr, SE0r, KPEr, PE0r, KSSr, LS0r, KPr, LP0r, TRELr, T1r, T2r, HSr, Q1r, Q2r, HSFr, Q1Fr,
 Q2Fr, NSUBr, NFINEr, FINEr, F0r, EFr, RVGr, RVEr, RLGr, RMRr, RREFr, E0r,
 RELr, SINCEr, NSTIMr, SUMVr, SUMSr, STATr, FAILr, FAILKr, FVHr, FREEr, NSKr, HASEVr, VCEr,
 OLDVr, LSDr, OLDSr, LSr, TSr, IAr, Fr, PHIAr, PHIEr, VFr, VSFr, HAr, QAr, QBr,
 FLIr, FLLOr, FLDr, FLSTARTr, FLENDr, LEFTr, FVX0h, FVY0h, FVX1h, FVY1h, FVLOh, FVHIh, FVBADr) = range(C0 + NC, C0 + NC + 70)
SAVE0 = C0 + NC + 70  # room for the 13 state rows: a copy of those the vector steps change, taken before them
FVX0 = SAVE0 + 13  # fv nodes (cm/s)
FVY0 = FVX0 + FV_MAX_NODES  # fv values
FVT0 = FVY0 + FV_MAX_NODES  # where each node pair starts to apply: x, but -inf / inf at the ends
NFIX = FVT0 + FV_MAX_NODES  # then the two filter rings (taps rows each)


@njit("uint64(int64, int64)", cache=True, error_model="numpy", forceinline=True)
def at(row, j):
    """Index of lane j's entry of a row of W (unsigned: no wrap-around code).  One signature:
    numba would otherwise compile it once per constant row (a literal type each)."""
    return np.uint64(row * LANES + j)


@njit(cache=True, error_model="numpy", forceinline=True)
def _c(W, j):
    return (W[at(C0, j)], W[at(C0 + 1, j)], W[at(C0 + 2, j)], W[at(C0 + 3, j)], W[at(C0 + 4, j)],
            W[at(C0 + 5, j)], W[at(C0 + 6, j)], W[at(C0 + 7, j)], W[at(C0 + 8, j)], W[at(C0 + 9, j)],
            W[at(C0 + 10, j)], W[at(C0 + 11, j)], W[at(C0 + 12, j)], W[at(C0 + 13, j)], W[at(C0 + 14, j)],
            W[at(C0 + 15, j)], W[at(C0 + 16, j)], W[at(C0 + 17, j)], W[at(C0 + 18, j)], W[at(C0 + 19, j)],
            W[at(C0 + 20, j)], W[at(C0 + 21, j)], W[at(C0 + 22, j)], W[at(C0 + 23, j)], W[at(C0 + 24, j)],
            W[at(C0 + 25, j)], W[at(C0 + 26, j)], W[at(C0 + 27, j)], W[at(C0 + 28, j)])


@njit(cache=True, error_model="numpy", forceinline=True)
def _snap(p):
    """p rounded to the nearest integer when within 1e-9 (relative) of it: a stimulus phase F t
    that is an integer up to rounding counts as one (60 Hz x 0.05 s = 3.0000000000000004).
    Inlined: a call keeps the loop around it scalar."""
    r = math.floor(p + 0.5)
    return r if abs(p - r) <= _SNAP * max(1.0, abs(p)) else p


@njit(cache=True, error_model="numpy", forceinline=True)
def _negative(p):
    """Is sin(2 pi p) < 0 (p already snapped)?"""
    return p - math.floor(p) > 0.5


@njit(cache=True, error_model="numpy", forceinline=True)
def _fv_held(v, W, j):
    """fv(v) on lane j's table (Simulink Interp-Extrap: linear inter- and extrapolation),
    y0 + (v - x0) (y1 - y0) / (x1 - x0), on the node pair held from the last sample (the
    filtered velocity crosses a node rarely).  Returns (fv, v outside that pair's range)."""
    x0 = W[at(FVX0h, j)]
    y0 = W[at(FVY0h, j)]
    x1 = W[at(FVX1h, j)]
    y1 = W[at(FVY1h, j)]
    inside = (v >= W[at(FVLOh, j)]) & (v < W[at(FVHIh, j)])
    return y0 + (v - x0) * (y1 - y0) / (x1 - x0), not inside


@njit(cache=True, error_model="numpy")
def _fv_pick(v, W, j):
    """Hold the node pair i of lane j's fv table whose range [FVT_i, FVT_i+1) holds v: the last
    pair with FVT_i <= v (pair 0 if none, as for NaN); returns fv(v) on it."""
    i = 0
    for q in range(1, FV_MAX_NODES - 1):
        if v >= W[at(FVT0 + q, j)]:
            i = q
    W[at(FVX0h, j)] = W[at(FVX0 + i, j)]
    W[at(FVY0h, j)] = W[at(FVY0 + i, j)]
    W[at(FVX1h, j)] = W[at(FVX0 + i + 1, j)]
    W[at(FVY1h, j)] = W[at(FVY0 + i + 1, j)]
    W[at(FVLOh, j)] = W[at(FVT0 + i, j)]
    W[at(FVHIh, j)] = W[at(FVT0 + i + 1, j)]
    return _fv_held(v, W, j)[0]


@njit(cache=True, error_model="numpy")
def _fl_pick(W, j):
    """Hold the fl piece of lane j's present CE length (for the next vector steps)."""
    c = _c(W, j)
    fi, lo, dl, start, end = fl_segment((W[at(X2, j)] - W[at(X1, j)]) * c[C_ILO], c)
    W[at(FLSTARTr, j)] = start
    W[at(FLIr, j)] = fi
    W[at(FLLOr, j)] = lo
    W[at(FLDr, j)] = dl
    W[at(FLENDr, j)] = end


@njit(cache=True, error_model="numpy", forceinline=True)
def _q(W, j, hs):
    """The twitch decay exp(-hs / (2 tau)) per half step: precomputed for the two usual steps."""
    if hs == W[at(HSr, j)]:
        return W[at(Q1r, j)], W[at(Q2r, j)]
    if hs == W[at(HSFr, j)]:
        return W[at(Q1Fr, j)], W[at(Q2Fr, j)]
    return math.exp(-0.5 * hs / W[at(T1r, j)]), math.exp(-0.5 * hs / W[at(T2r, j)])


@njit(cache=True, error_model="numpy", forceinline=True)
def _usual_step(W, j, nsk):
    """The RK4 step of a whole interval in nsk steps: the usual one or the finer one."""
    return W[at(HSr, j)] if nsk == W[at(NSUBr, j)] else W[at(HSFr, j)]


@njit(cache=True, error_model="numpy")
def _advance_lane(W, j, hs, n_steps, has_fl, has_spindle, has_stop):
    """n_steps RK4 steps of length hs for lane j alone, fl by the full lookup."""
    q1, q2 = _q(W, j, hs)
    c = _c(W, j)
    fvh = W[at(FVHr, j)]
    free = W[at(FREEr, j)]
    ef = W[at(EFr, j)]
    e1 = W[at(E1, j)]
    e2 = W[at(E2, j)]
    x1, v1, x2, v2 = W[at(X1, j)], W[at(V1, j)], W[at(X2, j)], W[at(V2, j)]
    x3, v3, lp = W[at(X3, j)], W[at(V3, j)], W[at(LP, j)]
    w1, w2, w3, w4 = W[at(WCE, j)], W[at(WLD, j)], W[at(DPE, j)], W[at(DPO, j)]
    for _ in range(n_steps):
        d = rk4_step(x1, v1, x2, v2, x3, v3, lp, hs, e1, e2, q1, q2, fvh, free, ef, c, has_fl, has_spindle, has_stop)
        x1 += d[0]
        v1 += d[1]
        x2 += d[2]
        v2 += d[3]
        x3 += d[4]
        v3 += d[5]
        lp += d[6]
        w1 += d[7]
        w2 += d[8]
        w3 += d[9]
        w4 += d[10]
        e1 *= q1 * q1
        e2 *= q2 * q2
    W[at(X1, j)], W[at(V1, j)], W[at(X2, j)], W[at(V2, j)] = x1, v1, x2, v2
    W[at(X3, j)], W[at(V3, j)], W[at(LP, j)] = x3, v3, lp
    W[at(WCE, j)], W[at(WLD, j)], W[at(DPE, j)], W[at(DPO, j)] = w1, w2, w3, w4
    W[at(E1, j)] = e1
    W[at(E2, j)] = e2


@njit(cache=True, error_model="numpy")
def _exact_interval(W, j, saved, has_fl, has_spindle, has_stop):
    """Lane j's interval again from its saved state (the first ``saved`` state rows and the
    twitch exponentials: what the vector steps change), fl by the full lookup (its CE length
    left the piece held for the vector steps); then the piece of its new length is held."""
    for i in range(saved):
        W[at(X1 + i, j)] = W[at(SAVE0 + i, j)]
    W[at(E1, j)] = W[at(SAVE0 + E1, j)]
    W[at(E2, j)] = W[at(SAVE0 + E2, j)]
    nsk = W[at(NSKr, j)]
    # has_fl (true here) passed on, not a literal True: one typing of _advance_lane, not two
    _advance_lane(W, j, _usual_step(W, j, nsk), int(nsk), has_fl, has_spindle, has_stop)
    _fl_pick(W, j)


@njit(cache=True, error_model="numpy")
def _event_interval(W, j, t, t_end, dt, single_twitch, integrated_phase, end_mode, has_fl, has_spindle, has_stop):
    """Lane j over [t, t_end] with a stimulus or the release inside: the interval is cut there
    (each piece gets the steps of its share of the interval), the event applied, and so on."""
    phi_a = W[at(PHIAr, j)]
    phi_e = W[at(PHIEr, j)]
    F = W[at(Fr, j)]
    ta = t
    nsk = W[at(NSKr, j)]
    n = math.floor(phi_a) + 1.0
    trel = W[at(TRELr, j)]
    released = W[at(RELr, j)] != 0.0
    while True:
        tn = t_end
        is_stim = False
        if not single_twitch and n < phi_e:
            tn = t + (n - phi_a) / F if integrated_phase else n / F
            is_stim = True
        is_rel = False
        if end_mode == END_HELD and not released and ta + _SNAP * dt < trel < tn - _SNAP * dt:
            tn = trel
            is_stim = False
            is_rel = True
        if tn >= t_end:
            break
        steps = max(1, int(math.ceil(nsk * (tn - ta) / dt - 1e-9)))
        _advance_lane(W, j, (tn - ta) / steps, steps, has_fl, has_spindle, has_stop)
        ta = tn
        if is_stim:
            W[at(SINCEr, j)] = 0.0
            nsk = W[at(NFINEr, j)]
            W[at(NSTIMr, j)] += 1.0
            n += 1.0
            W[at(E1, j)] = 1.0
            W[at(E2, j)] = 1.0
        if is_rel or (end_mode == END_HELD and not released and trel <= ta + _SNAP * dt):
            released = True
            W[at(RELr, j)] = 1.0
            W[at(FREEr, j)] = 1.0
    if ta == t:
        _advance_lane(W, j, _usual_step(W, j, nsk), int(nsk), has_fl, has_spindle, has_stop)
    else:
        steps = max(1, int(math.ceil(nsk * (t_end - ta) / dt - 1e-9)))
        _advance_lane(W, j, (t_end - ta) / steps, steps, has_fl, has_spindle, has_stop)


#: (row of W, row of the parameter matrix P / of the derived constants D) copied into each lane.
_FROM_P = np.array([(MMr, MM), (MLr, ML), (KSEr, KSE), (SE0r, SE0), (KPEr, KPE), (PE0r, PE0), (KSSr, KSS),
                    (LS0r, LS0), (KPr, KP), (LP0r, LP0), (TRELr, TREL), (T1r, T1), (T2r, T2), (RVGr, RVG),
                    (RVEr, RVE), (RLGr, RLG), (RMRr, RMR), (RREFr, RREF)], dtype=np.int64)
_FROM_D = np.array([(HSr, D_HS), (Q1r, D_Q1), (Q2r, D_Q2), (HSFr, D_HSF), (Q1Fr, D_Q1F), (Q2Fr, D_Q2F)],
                   dtype=np.int64)


@njit(cache=True, error_model="numpy")
def _load_lane(W, j, r, P, D, S, E, e0, fly, fvx, fvy, fvn, ef_all, f_all, n_sub_all, n_fine_all, fine_all,
               n_samples):
    """Lane j of W := run r's initial state, constants and tables."""
    c = _consts(P, D, fly, r)
    for i in range(7):
        W[at(X1 + i, j)] = S[i, r]
    W[at(E1, j)] = E[0, r]
    W[at(E2, j)] = E[1, r]
    for i in range(NC):
        W[at(C0 + i, j)] = c[i]
    for i in range(_FROM_P.shape[0]):
        W[at(_FROM_P[i, 0], j)] = P[_FROM_P[i, 1], r]
    for i in range(_FROM_D.shape[0]):
        W[at(_FROM_D[i, 0], j)] = D[_FROM_D[i, 1], r]
    W[at(NSUBr, j)] = n_sub_all[r]
    W[at(NFINEr, j)] = n_fine_all[r]
    W[at(FINEr, j)] = fine_all[r]
    W[at(F0r, j)] = f_all[r]
    W[at(EFr, j)] = ef_all[r]
    W[at(E0r, j)] = e0[r]
    last = fvn[r] - 2  # the last node pair
    for i in range(FV_MAX_NODES):
        # nodes past the table's end repeat its last node, never picked (their FVT is inf)
        W[at(FVX0 + i, j)] = fvx[r, min(i, fvn[r] - 1)]
        W[at(FVY0 + i, j)] = fvy[r, min(i, fvn[r] - 1)]
        W[at(FVT0 + i, j)] = -np.inf if i == 0 else (fvx[r, i] if i <= last else np.inf)
    W[at(FVLOh, j)] = np.inf  # no fv node pair held yet: the first sample picks one
    W[at(FVHIh, j)] = -np.inf
    _fl_pick(W, j)
    W[at(FAILKr, j)] = n_samples


@njit(cache=True, error_model="numpy")
def _flush(B, n, flat, n_samples, b, lanes, k0, scale):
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


#: The kernel columns (:data:`musclepipe.numerics.kernel.COLUMNS`) that are a row of W as the sample hit
#: leaves it (-1: computed by :func:`_gather`).
_ROW_OF = np.array([X3, -1, VCEr, VFr, -1, -1, -1, FVHr, -1, LSr, TSr, VSFr, IAr, Fr, WCE, WLD, -1, -1, NSTIMr],
                   dtype=np.int64)


@njit(cache=True, error_model="numpy", forceinline=True)
def _gather(W, nl, col, B, row, has_fl, has_spindle, has_stop):
    """Kernel column col (:data:`musclepipe.numerics.kernel.COLUMNS`, SI units) of the nl lanes at this
    sample hit (state and held inputs as the sample left them, before the interval's steps) to
    row ``row`` of the output block B.  Only the kept columns are computed, each in its own loop
    over the lanes (nl = 1 as a constant for a run alone: the loop disappears)."""
    src = _ROW_OF[col]
    if 9 <= col <= 11 and not has_spindle:
        for j in range(nl):
            B[at(row, j)] = np.nan
    elif src >= 0:
        for j in range(nl):
            B[at(row, j)] = W[at(src, j)]
    elif col == 1:
        for j in range(nl):
            B[at(row, j)] = W[at(X2, j)] - W[at(X1, j)]
    elif col == 4:
        for j in range(nl):
            B[at(row, j)] = W[at(KSEr, j)] * (W[at(X3, j)] - W[at(X2, j)] - W[at(SE0r, j)])
    elif col == 5:
        for j in range(nl):
            B[at(row, j)] = W[at(KSEr, j)] * (W[at(X1, j)] - W[at(SE0r, j)])
    elif col == 6 or col == 8:
        for j in range(nl):
            hv = W[at(C0 + C_A1, j)] * W[at(E1, j)] - W[at(C0 + C_A2, j)] * W[at(E2, j)]
            fce = W[at(C0 + C_GAIN, j)] * hv * W[at(FVHr, j)]
            flv = 1.0
            if has_fl:
                flv = _fl((W[at(X2, j)] - W[at(X1, j)]) * W[at(C0 + C_ILO, j)], _c(W, j))
                fce *= flv
            B[at(row, j)] = fce if col == 6 else flv
    elif col == 16:
        for j in range(nl):
            B[at(row, j)] = W[at(DPE, j)] + W[at(DPO, j)]
    else:  # 17
        for j in range(nl):
            B[at(row, j)] = _energy_of(
                W[at(X1, j)], W[at(V1, j)], W[at(X2, j)], W[at(V2, j)], W[at(X3, j)], W[at(V3, j)],
                W[at(LP, j)], W[at(MMr, j)], W[at(MLr, j)], W[at(KSEr, j)], W[at(SE0r, j)], W[at(KPEr, j)],
                W[at(PE0r, j)], W[at(KSSr, j)], W[at(LS0r, j)], W[at(KPr, j)], W[at(LP0r, j)], _c(W, j),
                has_spindle, has_stop) - W[at(E0r, j)]


@njit(cache=True, error_model="numpy", forceinline=True)
def _vector_steps(W, nl, nmax, has_fl, has_spindle, has_stop, energy_t):
    """nmax RK4 steps of every lane without an inner event (h = 0 past a lane's own count).  fl
    on the node pair held in the FL rows; LEFT records a lane whose CE length left it.  The work
    and dissipation states are integrated only if ``energy_t`` is :data:`musclepipe.numerics.kernel.ON`
    (a compile-time part, like fl and the spindle: without it their code is not there)."""
    for s in range(nmax):
        for j in range(nl):
            on = s < W[at(NSKr, j)]
            ha, qa, qb = W[at(HAr, j)], W[at(QAr, j)], W[at(QBr, j)]
            hs = ha if on else 0.0
            q1 = qa if on else 1.0
            q2 = qb if on else 1.0
            seg = (W[at(FLIr, j)], W[at(FLLOr, j)], W[at(FLDr, j)], W[at(FLSTARTr, j)], W[at(FLENDr, j)])
            d = rk4_step(W[at(X1, j)], W[at(V1, j)], W[at(X2, j)], W[at(V2, j)], W[at(X3, j)], W[at(V3, j)],
                         W[at(LP, j)], hs, W[at(E1, j)], W[at(E2, j)], q1, q2, W[at(FVHr, j)], W[at(FREEr, j)],
                         W[at(EFr, j)], _c(W, j), has_fl, has_spindle, has_stop, seg)
            W[at(X1, j)] += d[0]
            W[at(V1, j)] += d[1]
            W[at(X2, j)] += d[2]
            W[at(V2, j)] += d[3]
            W[at(X3, j)] += d[4]
            W[at(V3, j)] += d[5]
            if has_spindle:
                W[at(LP, j)] += d[6]
            if len(energy_t) > 0:
                W[at(WCE, j)] += d[7]
                W[at(WLD, j)] += d[8]
                W[at(DPE, j)] += d[9]
                if has_spindle:
                    W[at(DPO, j)] += d[10]
            W[at(E1, j)] *= q1 * q1
            W[at(E2, j)] *= q2 * q2
            if has_fl:
                W[at(LEFTr, j)] = max(W[at(LEFTr, j)], d[11])


@njit(cache=True, error_model="numpy")
def run_lanes(P, ef_all, f_all, fvx, fvy, fvn, fly, n_sub_all, n_fine_all, fine_all, n_samples, has_fv, fl_t,
              spindle_t, has_stop, has_reflex, end_mode, single_twitch, integrated_phase, cols, scale, out,
              status, fail_time):
    """Simulate R runs of one model for n_samples sample hits each (t = k * filter_period).

    P (len(LAYOUT), R) parameters; ef_all, f_all (R,) load (N) and base frequency (Hz); fv
    tables (R, nodes) with node counts fvn; fl tables (R, 9); per run (R,) int arrays:
    n_sub_all RK4 steps per interval, n_fine_all steps in the first ``fine_all`` intervals
    after a stimulus (the CE force jumps there and excites the fast damper mode, see
    :func:`musclepipe.numerics.solve.fine_window`); fl_t, spindle_t: :data:`musclepipe.numerics.kernel.ON` /
    ``OFF`` (compile-time parts); has_fv, has_stop, has_reflex, single_twitch,
    integrated_phase: booleans; end_mode: ``END_*``.  cols: the kernel columns to keep
    (:data:`musclepipe.numerics.kernel.COLUMNS`), scale: their unit factors.  Writes
    out (R, len(cols), n_samples) = each kept column * scale (the sample times, k *
    filter_period, are not written: :mod:`musclepipe.numerics.frames` shares one array of them);
    status[r] = 1 and fail_time[r] when run r diverged (its samples from then on are NaN).  All
    runs share filter_period and filter_taps.
    """
    has_fl = len(fl_t) > 0
    has_spindle = len(spindle_t) > 0
    R = P.shape[1]
    S, D, E, e0 = prologue(P, fly, n_sub_all, n_fine_all, spindle_t, has_stop)
    taps = int(P[TAPS, 0])
    dt = P[DT, 0]
    BUFV = NFIX
    BUFS = NFIX + taps
    ncols = cols.shape[0]
    need_energy = False  # the work, dissipation and energy columns need the energy states
    for ci in range(ncols):
        need_energy = need_energy or 14 <= cols[ci] <= 17
    # the leading state rows the vector steps change (x1 .. v3, the pole, the work terms)
    saved = 11 if need_energy else (7 if has_spindle else 6)
    W = np.zeros((NFIX + 2 * taps) * LANES)
    kb = max(32, min(KB_PER_COLUMN * ncols, KB_BYTES // (8 * LANES * max(1, ncols))))  # samples per flush
    B = np.zeros(kb * max(1, ncols) * LANES)  # the output block: the kept columns of kb samples
    flat = out.reshape(-1)  # flat unsigned indices: unit-stride stores, not scatters
    for r in range(R):
        status[r] = STATUS_OK
        fail_time[r] = np.nan
    for b in range(0, R, LANES):
        W[:] = 0.0
        nl = min(LANES, R - b)  # lanes holding a run of this block (the loops run over these)
        for j in range(nl):
            _load_lane(W, j, b + j, P, D, S, E, e0, fly, fvx, fvy, fvn, ef_all, f_all, n_sub_all, n_fine_all,
                       fine_all, n_samples)
        sl = 0
        k0 = 0
        held = end_mode == END_HELD
        for k in range(n_samples):
            t = k * dt
            t_end = (k + 1) * dt
            first = k == 0
            # --- sample hit, part 1: the spindle chain (its own loop: it has branches)
            if has_spindle:
                for j in range(nl):
                    L = W[at(X2, j)] - W[at(X1, j)]
                    Ldot = W[at(V2, j)] - W[at(V1, j)]
                    ts, _, _, _, ls, lsd = _spindle(L, Ldot, W[at(LP, j)], _c(W, j), has_stop)
                    W[at(TSr, j)] = ts
                    W[at(LSr, j)] = ls
                    W[at(LSDr, j)] = lsd
                for j in range(nl):
                    W[at(OLDSr, j)] = W[at(BUFS + sl, j)]
                    W[at(BUFS + sl, j)] = W[at(LSDr, j)]
                    ss = W[at(SUMSr, j)] + (W[at(LSDr, j)] - W[at(OLDSr, j)])
                    W[at(SUMSr, j)] = ss
                    W[at(VSFr, j)] = ss / taps
            # --- part 2: the CE velocity into its filter ring (one slot for all lanes)
            for j in range(nl):
                W[at(VCEr, j)] = -(W[at(V2, j)] - W[at(V1, j)])
            ring = at(BUFV + sl, 0)  # a run-time row: flat loops, one overlap check each
            for j in range(np.uint64(nl)):
                W[at(OLDVr, 0) + j] = W[ring + j]
            for j in range(np.uint64(nl)):
                W[ring + j] = W[at(VCEr, 0) + j]
            sl = sl + 1 if sl + 1 < taps else 0
            # --- part 3: the Ia rate (a pow: scalar)
            if has_reflex:
                for j in range(nl):
                    ia = 0.0
                    d_mm = (W[at(LSr, j)] - W[at(RREFr, j)]) * 1000.0
                    v_mms = W[at(VSFr, j)] * 1000.0
                    if d_mm > 0.0 and v_mms > 0.0:
                        ia = W[at(RVGr, j)] * v_mms ** W[at(RVEr, j)] + W[at(RLGr, j)] * d_mm + W[at(RMRr, j)]
                    elif d_mm > 0.0 and v_mms < 0.0:
                        ia = W[at(RLGr, j)] * d_mm
                    W[at(IAr, j)] = ia
            # --- part 4, one loop of selects (vectorised): end condition, moving average, held fv,
            # stimulus at the hit, divergence, the plan of the interval
            for j in range(nl):
                rel = W[at(RELr, j)]
                trel = W[at(TRELr, j)]
                rel = 1.0 if held & (rel == 0.0) & (t >= trel - _SNAP * dt) else rel
                W[at(RELr, j)] = rel
                free = 1.0 if (end_mode == END_FREE) | (rel != 0.0) else 0.0
                W[at(FREEr, j)] = free
                x1, v1, x2, v2 = W[at(X1, j)], W[at(V1, j)], W[at(X2, j)], W[at(V2, j)]
                x3, v3, lp = W[at(X3, j)], W[at(V3, j)], W[at(LP, j)]
                L = x2 - x1
                vce = W[at(VCEr, j)]
                sv = W[at(SUMVr, j)] + (vce - W[at(OLDVr, j)])
                W[at(SUMVr, j)] = sv
                vf = sv / taps
                fvh = 1.0
                if has_fv:
                    fvh, bad = _fv_held(vf * 100.0, W, j)
                    W[at(FVBADr, j)] = 1.0 if bad else 0.0
                W[at(VFr, j)] = vf
                W[at(FVHr, j)] = fvh
                F = W[at(F0r, j)] + W[at(IAr, j)]
                W[at(Fr, j)] = F
                pe = W[at(PHIEr, j)]  # the phase at the end of the last interval
                phi_a = pe if integrated_phase else _snap(F * t)
                stim = first | ((not single_twitch) & ((pe == math.floor(pe)) | (_negative(pe) & (not _negative(phi_a)))))
                since, nst, e1, e2 = W[at(SINCEr, j)], W[at(NSTIMr, j)], W[at(E1, j)], W[at(E2, j)]
                since = 0.0 if stim else since + 1.0  # intervals since the last stimulus
                nst = nst + 1.0 if stim else nst
                e1 = 1.0 if stim else e1
                e2 = 1.0 if stim else e2
                W[at(SINCEr, j)] = since
                W[at(NSTIMr, j)] = nst
                W[at(E1, j)] = e1
                W[at(E2, j)] = e2
                if has_fl:
                    W[at(LEFTr, j)] = 0.0
                wce, wld, dpe, dpo = W[at(WCE, j)], W[at(WLD, j)], W[at(DPE, j)], W[at(DPO, j)]
                check = (((((((((x1 + v1) + x2) + v2) + x3) + v3) + lp) + wce) + wld) + dpe) + dpo
                stat, failt, failk = W[at(STATr, j)], W[at(FAILr, j)], W[at(FAILKr, j)]
                bad = (not math.isfinite(check)) & (stat == 0.0)
                W[at(STATr, j)] = 1.0 if bad else stat
                W[at(FAILr, j)] = t if bad else failt
                W[at(FAILKr, j)] = k if bad else failk
                phi_e = _snap(phi_a + F * dt) if integrated_phase else _snap(F * t_end)
                W[at(PHIAr, j)] = phi_a
                W[at(PHIEr, j)] = phi_e
                nfine, nsub, fine = W[at(NFINEr, j)], W[at(NSUBr, j)], W[at(FINEr, j)]
                nsk = nfine if since < fine else nsub
                W[at(NSKr, j)] = nsk
                n = math.floor(phi_a) + 1.0
                ev = ((not single_twitch) & (n < phi_e)) | (held & (rel == 0.0) & (t + _SNAP * dt < trel)
                                                            & (trel < t_end - _SNAP * dt))
                W[at(HASEVr, j)] = 1.0 if ev else 0.0
                # the twitch decay factors of the lane's step (precomputed for its two usual steps)
                usual = nsk == nsub
                hs, hsf, q1, q1f, q2, q2f = (W[at(HSr, j)], W[at(HSFr, j)], W[at(Q1r, j)], W[at(Q1Fr, j)],
                                             W[at(Q2r, j)], W[at(Q2Fr, j)])
                W[at(HAr, j)] = 0.0 if ev else (hs if usual else hsf)
                W[at(QAr, j)] = 1.0 if ev else (q1 if usual else q1f)
                W[at(QBr, j)] = 1.0 if ev else (q2 if usual else q2f)
            # --- lanes whose filtered velocity left the held fv node pair: pick the pair again
            if has_fv:
                anybad = False
                for j in range(nl):
                    anybad |= W[at(FVBADr, j)] != 0.0
                if anybad:
                    for j in range(nl):
                        if W[at(FVBADr, j)] != 0.0:
                            W[at(FVHr, j)] = _fv_pick(W[at(VFr, j)] * 100.0, W, j)
            # integer and boolean reductions: LLVM vectorises those (a float sum it must not reorder)
            nmax = 0  # the most steps a lane without an inner event takes in this interval
            anyev = False  # a lane with one
            for j in range(nl):
                ev = W[at(HASEVr, j)] != 0.0
                nmax = max(nmax, 0 if ev else int(W[at(NSKr, j)]))
                anyev |= ev
            # --- the sample's kept columns (only those are computed) into the output block,
            # flushed every kb samples (the transposition to each lane's rows is then done in
            # the cache)
            if nl == 1:  # straight to the run's rows
                for ci in range(ncols):
                    _gather(W, 1, cols[ci], B, ci, has_fl, has_spindle, has_stop)
                    flat[np.uint64((b * ncols + ci) * n_samples + k)] = B[at(ci, 0)] * scale[ci]
            elif ncols > 0:
                kk = k - k0
                for ci in range(ncols):
                    _gather(W, nl, cols[ci], B, kk * ncols + ci, has_fl, has_spindle, has_stop)
                if kk == kb - 1 or k == n_samples - 1:
                    _flush(B, kk + 1, flat, n_samples, b, nl, k0, scale)
                    k0 = k + 1
            if k == n_samples - 1:
                break
            # --- the vector path: every lane without an inner event, its own step count
            if has_fl:
                for i in range(np.uint64(saved * LANES)):
                    W[at(SAVE0, 0) + i] = W[at(X1, 0) + i]
                for i in range(np.uint64(2 * LANES)):
                    W[at(SAVE0 + E1, 0) + i] = W[at(E1, 0) + i]
            if need_energy:
                _vector_steps(W, nl, nmax, has_fl, has_spindle, has_stop, ON)
            else:
                _vector_steps(W, nl, nmax, has_fl, has_spindle, has_stop, OFF)
            # --- the scalar paths: lanes whose CE length left the held fl node pair, and lanes
            # with a stimulus or the release inside the interval
            if has_fl:
                left = False
                for j in range(nl):
                    left |= (W[at(LEFTr, j)] != 0.0) & (W[at(HASEVr, j)] == 0.0)
                if left:
                    for j in range(nl):
                        if W[at(LEFTr, j)] != 0.0 and W[at(HASEVr, j)] == 0.0:
                            _exact_interval(W, j, saved, has_fl, has_spindle, has_stop)
            if anyev:
                for j in range(nl):
                    if W[at(HASEVr, j)] != 0.0:
                        _event_interval(W, j, t, t_end, dt, single_twitch, integrated_phase, end_mode, has_fl,
                                        has_spindle, has_stop)
                        if has_fl:
                            _fl_pick(W, j)
        for j in range(nl):
            if W[at(STATr, j)] != 0.0:
                status[b + j] = STATUS_DIVERGED
                fail_time[b + j] = W[at(FAILr, j)]
                out[b + j, :, int(W[at(FAILKr, j)]):] = np.nan
