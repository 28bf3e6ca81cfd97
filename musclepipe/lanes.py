"""The kernel's driver: runs of one model advanced over the sample hits LANES at a time, so that
the CPU's vector units carry several runs at once.  Every run, in a batch or alone
(:func:`musclepipe.simulate` is a batch of one), goes through :func:`run_lanes`.

Semantics (SPEC §4, :mod:`musclepipe.kernel`): at each sample hit the CE velocity (and the
spindle SE velocity) enters its moving-average filter, fv and the Ia rate are evaluated and
held, a stimulus on the hit resets the twitch, the sample is recorded; then the mechanics is
integrated over the interval with RK4, split exactly at a stimulus or the release inside it.

Layout, and why:

* Everything a run needs in the step loop (state, twitch exponentials, the constants tuple of
  :func:`musclepipe.kernel._consts`, held inputs) lives in one local array ``W`` of shape
  (rows, LANES), one column per run.  Its row stride is then a compile-time constant, so LLVM
  proves that the rows do not overlap and vectorises the loops over the lanes; over argument
  arrays it gave up ("too many memory checks needed").
* The RK4 step loop is a loop over lanes with no branch the vectoriser cannot turn into a
  select.  A lane that takes fewer steps in an interval (each lane takes the finer steps of
  :func:`musclepipe.solve.fine_window` after its own stimuli) runs the extra steps with h = 0,
  which changes no state (every increment is 0 * finite).
* An interval in which a lane has a stimulus or its release *inside* it (not on a sample hit)
  is done for that lane alone by the scalar event loop :func:`_event_interval`.
* So every lane performs exactly the operations of a run alone, in the same order: a run's
  numbers do not depend on its neighbours (tested bit for bit).
* Samples go to a block buffer in ``W`` (sample-major, so one sample's outputs share cache
  lines instead of one cache set) and are flushed every KB samples to the caller's rows,
  already in the caller's units and only for the requested columns.

The runs of one call share ``filter_period`` and ``filter_taps`` (one sample clock, one filter
slot); :func:`musclepipe.solve.simulate_batch` groups them so.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernel import (
    _SNAP, C_A1, C_A2, C_GAIN, C_ILO, D_HS, D_HSF, D_Q1, D_Q1F, D_Q2, D_Q2F, DT, END_FREE, END_HELD,
    KP, KPE, KSE, KSS, LP0, LS0, ML, MM, NCOL, PE0, RLG, RMR, RREF, RVE, RVG, SE0, STATUS_DIVERGED,
    STATUS_OK, T1, T2, TAPS, TREL, _consts, _energy_of, _fl, _negative, _snap, _spindle, prologue,
    rk4_step,
)
from .relations import FV_MAX_NODES

#: Runs advanced together (two AVX2 vectors of doubles; 16 and 32 measured no faster).
LANES = 8
#: Samples buffered per lane before a flush to the output rows.
KB = 64

NC = 29  # length of the constants tuple of kernel._consts
# --- rows of W -----------------------------------------------------------------------------
(X1, V1, X2, V2, X3, V3, LP, WCE, WLD, DPE, DPO, E1, E2) = range(13)
C0 = 13  # the constants tuple, NC rows
(MMr, MLr, KSEr, SE0r, KPEr, PE0r, KSSr, LS0r, KPr, LP0r, TRELr, T1r, T2r, HSr, Q1r, Q2r, HSFr, Q1Fr,
 Q2Fr, NSUBr, NFINEr, FINEr, F0r, EFr, RVGr, RVEr, RLGr, RMRr, RREFr, E0r, FVNr,
 RELr, SINCEr, NSTIMr, PHIPr, SUMVr, SUMSr, STATr, FAILr, FAILKr, FVHr, FREEr, NSKr, HASEVr, VCEr,
 OLDVr, LSDr, OLDSr, LSr, TSr, IAr, Fr, PHIAr, PHIEr, Lr, VFr, VSFr, HAr, QAr, QBr, FVIr) = range(C0 + NC, C0 + NC + 61)
FVX0 = C0 + NC + 61
FVY0 = FVX0 + FV_MAX_NODES
OUT0 = FVY0 + FV_MAX_NODES  # this sample's NCOL outputs
NFIX = OUT0 + NCOL  # then the two filter rings (taps rows each) and the output block (KB * NCOL)


@njit(cache=True, error_model="numpy", forceinline=True)
def _c(W, j):
    return (W[C0, j], W[C0 + 1, j], W[C0 + 2, j], W[C0 + 3, j], W[C0 + 4, j], W[C0 + 5, j], W[C0 + 6, j],
            W[C0 + 7, j], W[C0 + 8, j], W[C0 + 9, j], W[C0 + 10, j], W[C0 + 11, j], W[C0 + 12, j],
            W[C0 + 13, j], W[C0 + 14, j], W[C0 + 15, j], W[C0 + 16, j], W[C0 + 17, j], W[C0 + 18, j],
            W[C0 + 19, j], W[C0 + 20, j], W[C0 + 21, j], W[C0 + 22, j], W[C0 + 23, j], W[C0 + 24, j],
            W[C0 + 25, j], W[C0 + 26, j], W[C0 + 27, j], W[C0 + 28, j])


@njit(cache=True, error_model="numpy", forceinline=True)
def _fv_lane(v, W, j):
    """fv(v) on lane j's table: linear interpolation and extrapolation (Simulink Interp-Extrap).
    The search starts from the lane's previous node pair (the velocity moves little per sample)."""
    n = int(W[FVNr, j])
    i = int(W[FVIr, j])
    while i > 0 and v < W[FVX0 + i, j]:
        i -= 1
    while i < n - 2 and v >= W[FVX0 + i + 1, j]:
        i += 1
    W[FVIr, j] = i
    x0 = W[FVX0 + i, j]
    y0 = W[FVY0 + i, j]
    return y0 + (v - x0) * (W[FVY0 + i + 1, j] - y0) / (W[FVX0 + i + 1, j] - x0)


@njit(cache=True, error_model="numpy", forceinline=True)
def _q(W, j, hs):
    """The twitch decay exp(-hs / (2 tau)) per half step: precomputed for the two usual steps."""
    if hs == W[HSr, j]:
        return W[Q1r, j], W[Q2r, j]
    if hs == W[HSFr, j]:
        return W[Q1Fr, j], W[Q2Fr, j]
    return math.exp(-0.5 * hs / W[T1r, j]), math.exp(-0.5 * hs / W[T2r, j])


@njit(cache=True, error_model="numpy")
def _advance_lane(W, j, hs, n_steps, has_fl, has_spindle, has_stop):
    """n_steps RK4 steps of length hs for lane j alone (the pieces of an interval with an event)."""
    q1, q2 = _q(W, j, hs)
    c = _c(W, j)
    fvh = W[FVHr, j]
    free = W[FREEr, j]
    ef = W[EFr, j]
    e1 = W[E1, j]
    e2 = W[E2, j]
    x1, v1, x2, v2, x3, v3, lp = W[X1, j], W[V1, j], W[X2, j], W[V2, j], W[X3, j], W[V3, j], W[LP, j]
    w1, w2, w3, w4 = W[WCE, j], W[WLD, j], W[DPE, j], W[DPO, j]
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
    W[X1, j], W[V1, j], W[X2, j], W[V2, j], W[X3, j], W[V3, j], W[LP, j] = x1, v1, x2, v2, x3, v3, lp
    W[WCE, j], W[WLD, j], W[DPE, j], W[DPO, j] = w1, w2, w3, w4
    W[E1, j] = e1
    W[E2, j] = e2


@njit(cache=True, error_model="numpy")
def _event_interval(W, j, t, t_end, dt, single_twitch, integrated_phase, end_mode, has_fl, has_spindle, has_stop):
    """Lane j over [t, t_end] with a stimulus or the release inside: the interval is cut there
    (each piece gets the steps of its share of the interval), the event applied, and so on."""
    phi_a = W[PHIAr, j]
    phi_e = W[PHIEr, j]
    F = W[Fr, j]
    ta = t
    nsk = W[NSKr, j]
    n = math.floor(phi_a) + 1.0
    trel = W[TRELr, j]
    released = W[RELr, j] != 0.0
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
            W[SINCEr, j] = 0.0
            nsk = W[NFINEr, j]
            W[NSTIMr, j] += 1.0
            n += 1.0
            W[E1, j] = 1.0
            W[E2, j] = 1.0
        if is_rel or (end_mode == END_HELD and not released and trel <= ta + _SNAP * dt):
            released = True
            W[RELr, j] = 1.0
            W[FREEr, j] = 1.0
    if ta == t:
        _advance_lane(W, j, W[HSr, j] if nsk == W[NSUBr, j] else W[HSFr, j], int(nsk), has_fl, has_spindle, has_stop)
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
        W[X1 + i, j] = S[i, r]
    W[E1, j] = E[0, r]
    W[E2, j] = E[1, r]
    for i in range(NC):
        W[C0 + i, j] = c[i]
    for i in range(_FROM_P.shape[0]):
        W[_FROM_P[i, 0], j] = P[_FROM_P[i, 1], r]
    for i in range(_FROM_D.shape[0]):
        W[_FROM_D[i, 0], j] = D[_FROM_D[i, 1], r]
    W[NSUBr, j] = n_sub_all[r]
    W[NFINEr, j] = n_fine_all[r]
    W[FINEr, j] = fine_all[r]
    W[F0r, j] = f_all[r]
    W[EFr, j] = ef_all[r]
    W[E0r, j] = e0[r]
    W[FVNr, j] = fvn[r]
    for i in range(FV_MAX_NODES):
        W[FVX0 + i, j] = fvx[r, i]
        W[FVY0 + i, j] = fvy[r, i]
    W[FAILKr, j] = n_samples


@njit(cache=True, error_model="numpy")
def _flush(W, OUTB, n, out, b, lanes, k0, cols, scale):
    """The block's first n samples of the kept columns, scaled, to out[b + lane, :, k0:k0 + n]."""
    for j in range(lanes):
        for ci in range(cols.shape[0]):
            row = OUTB + cols[ci]
            sc = scale[ci]
            for q in range(n):
                out[b + j, ci, k0 + q] = W[row + q * NCOL, j] * sc


@njit(cache=True, error_model="numpy")
def run_lanes(P, ef_all, f_all, fvx, fvy, fvn, fly, n_sub_all, n_fine_all, fine_all, n_samples, has_fv, fl_t,
              spindle_t, has_stop, has_reflex, end_mode, single_twitch, integrated_phase, cols, scale, out,
              status, fail_time):
    """Simulate R runs of one model for n_samples sample hits each (t = k * filter_period).

    P (len(LAYOUT), R) parameters; ef_all, f_all (R,) load (N) and base frequency (Hz); fv
    tables (R, nodes) with node counts fvn; fl tables (R, 9); per run (R,) int arrays:
    n_sub_all RK4 steps per interval, n_fine_all steps in the first ``fine_all`` intervals
    after a stimulus (the CE force jumps there and excites the fast damper mode, see
    :func:`musclepipe.solve.fine_window`); fl_t, spindle_t: :data:`musclepipe.kernel.ON` /
    ``OFF`` (compile-time parts); has_fv, has_stop, has_reflex, single_twitch,
    integrated_phase: booleans; end_mode: ``END_*``.  cols: the kernel columns to keep
    (:data:`musclepipe.kernel.COLUMNS`), scale: their unit factors.  Writes
    out (R, len(cols), n_samples) = column * scale; status[r] = 1 and fail_time[r] when run r
    diverged (its samples from then on are NaN).  All runs share filter_period and filter_taps.
    """
    has_fl = len(fl_t) > 0
    has_spindle = len(spindle_t) > 0
    R = P.shape[1]
    S, D, E, e0 = prologue(P, fly, n_sub_all, n_fine_all, spindle_t, has_stop)
    taps = int(P[TAPS, 0])
    dt = P[DT, 0]
    BUFV = NFIX
    BUFS = NFIX + taps
    OUTB = NFIX + 2 * taps
    ncols = cols.shape[0]
    need_energy = False
    need_fl = False
    for ci in range(ncols):
        need_energy = need_energy or cols[ci] == 17
        need_fl = need_fl or cols[ci] == 6 or cols[ci] == 8
    W = np.zeros((OUTB + NCOL * KB, LANES))
    for r in range(R):
        status[r] = STATUS_OK
        fail_time[r] = np.nan
    for b in range(0, R, LANES):
        W[:, :] = 0.0
        for j in range(LANES):
            # a short last block repeats its last run in the spare lanes; those are not written
            _load_lane(W, j, min(b + j, R - 1), P, D, S, E, e0, fly, fvx, fvy, fvn, ef_all, f_all, n_sub_all,
                       n_fine_all, fine_all, n_samples)
        nl = min(LANES, R - b)  # lanes holding a run of this block
        sl = 0
        k0 = 0
        for k in range(n_samples):
            t = k * dt
            # --- sample hit, part 1: end condition, CE (and spindle SE) velocity
            for j in range(nl):
                rel = W[RELr, j]
                if end_mode == END_HELD and rel == 0.0 and t >= W[TRELr, j] - _SNAP * dt:
                    rel = 1.0
                W[RELr, j] = rel
                W[FREEr, j] = 1.0 if end_mode == END_FREE or rel != 0.0 else 0.0
                L = W[X2, j] - W[X1, j]
                Ldot = W[V2, j] - W[V1, j]
                W[Lr, j] = L
                W[VCEr, j] = -Ldot
                if has_spindle:
                    ts, _, _, _, ls, lsd = _spindle(L, Ldot, W[LP, j], _c(W, j), has_stop)
                    W[TSr, j] = ts
                    W[LSr, j] = ls
                    W[LSDr, j] = lsd
            # --- part 2: the filter rings (one slot for all lanes)
            for j in range(nl):
                W[OLDVr, j] = W[BUFV + sl, j]
                W[BUFV + sl, j] = W[VCEr, j]
            if has_spindle:
                for j in range(nl):
                    W[OLDSr, j] = W[BUFS + sl, j]
                    W[BUFS + sl, j] = W[LSDr, j]
            sl = sl + 1 if sl + 1 < taps else 0
            # --- part 3: moving averages and the held fv
            for j in range(nl):
                sv = W[SUMVr, j] + (W[VCEr, j] - W[OLDVr, j])
                W[SUMVr, j] = sv
                vf = sv / taps
                W[VFr, j] = vf
                W[FVHr, j] = _fv_lane(vf * 100.0, W, j) if has_fv else 1.0
                if has_spindle:
                    ss = W[SUMSr, j] + (W[LSDr, j] - W[OLDSr, j])
                    W[SUMSr, j] = ss
                    W[VSFr, j] = ss / taps
            # --- part 4: the Ia rate (a pow: scalar)
            if has_reflex:
                for j in range(nl):
                    ia = 0.0
                    d_mm = (W[LSr, j] - W[RREFr, j]) * 1000.0
                    v_mms = W[VSFr, j] * 1000.0
                    if d_mm > 0.0 and v_mms > 0.0:
                        ia = W[RVGr, j] * v_mms ** W[RVEr, j] + W[RLGr, j] * d_mm + W[RMRr, j]
                    elif d_mm > 0.0 and v_mms < 0.0:
                        ia = W[RLGr, j] * d_mm
                    W[IAr, j] = ia
            # --- part 5: stimulus at the hit, the sample's outputs, the plan of the interval
            t_end = (k + 1) * dt
            for j in range(nl):
                F = W[F0r, j] + W[IAr, j]
                W[Fr, j] = F
                pe = W[PHIPr, j]
                phi_a = pe if integrated_phase else _snap(F * t)
                if k == 0:
                    stim = True
                elif single_twitch:
                    stim = False
                else:
                    stim = pe == math.floor(pe) or (_negative(pe) and not _negative(phi_a))
                if stim:
                    W[SINCEr, j] = 0.0
                    W[NSTIMr, j] += 1.0
                    W[E1, j] = 1.0
                    W[E2, j] = 1.0
                c = _c(W, j)
                L = W[Lr, j]
                fvh = W[FVHr, j]
                hv = c[C_A1] * W[E1, j] - c[C_A2] * W[E2, j]
                flv = _fl(L * c[C_ILO], c) if has_fl and need_fl else 1.0
                x1, v1, x2, v2, x3, v3, lp = W[X1, j], W[V1, j], W[X2, j], W[V2, j], W[X3, j], W[V3, j], W[LP, j]
                W[OUT0, j] = x3
                W[OUT0 + 1, j] = L
                W[OUT0 + 2, j] = W[VCEr, j]
                W[OUT0 + 3, j] = W[VFr, j]
                W[OUT0 + 4, j] = W[KSEr, j] * (x3 - x2 - W[SE0r, j])
                W[OUT0 + 5, j] = W[KSEr, j] * (x1 - W[SE0r, j])
                W[OUT0 + 6, j] = c[C_GAIN] * hv * fvh * flv
                W[OUT0 + 7, j] = fvh
                W[OUT0 + 8, j] = flv
                W[OUT0 + 9, j] = W[LSr, j] if has_spindle else np.nan
                W[OUT0 + 10, j] = W[TSr, j] if has_spindle else np.nan
                W[OUT0 + 11, j] = W[VSFr, j] if has_spindle else np.nan
                W[OUT0 + 12, j] = W[IAr, j]
                W[OUT0 + 13, j] = F
                W[OUT0 + 14, j] = W[WCE, j]
                W[OUT0 + 15, j] = W[WLD, j]
                W[OUT0 + 16, j] = W[DPE, j] + W[DPO, j]
                W[OUT0 + 17, j] = 0.0 if not need_energy else _energy_of(x1, v1, x2, v2, x3, v3, lp, W[MMr, j], W[MLr, j], W[KSEr, j], W[SE0r, j],
                                             W[KPEr, j], W[PE0r, j], W[KSSr, j], W[LS0r, j], W[KPr, j], W[LP0r, j], c,
                                             has_spindle, has_stop) - W[E0r, j]
                W[OUT0 + 18, j] = W[NSTIMr, j]
                check = (((((((((x1 + v1) + x2) + v2) + x3) + v3) + lp) + W[WCE, j]) + W[WLD, j]) + W[DPE, j]) + W[DPO, j]
                if not math.isfinite(check) and W[STATr, j] == 0.0:
                    W[STATr, j] = 1.0
                    W[FAILr, j] = t
                    W[FAILKr, j] = k
                phi_e = _snap(phi_a + F * dt) if integrated_phase else _snap(F * t_end)
                W[PHIAr, j] = phi_a
                W[PHIEr, j] = phi_e
                nsk = W[NFINEr, j] if W[SINCEr, j] < W[FINEr, j] else W[NSUBr, j]
                W[NSKr, j] = nsk
                n = math.floor(phi_a) + 1.0
                ev = (not single_twitch) and n < phi_e
                trel = W[TRELr, j]
                if end_mode == END_HELD and W[RELr, j] == 0.0 and t + _SNAP * dt < trel < t_end - _SNAP * dt:
                    ev = True
                W[HASEVr, j] = 1.0 if ev else 0.0
            # --- the block buffer (sample-major: one sample's outputs are contiguous, which keeps
            # its rows off a single cache set), flushed every KB samples
            kk = k - k0
            base = OUTB + kk * NCOL
            if nl == LANES:  # a full block: the lanes of a column together (vector moves)
                for i in range(NCOL):
                    for j in range(LANES):
                        W[base + i, j] = W[OUT0 + i, j]
            else:  # lanes outside: a loop per column would pay a run-time overlap check per column
                for j in range(nl):
                    for i in range(NCOL):
                        W[base + i, j] = W[OUT0 + i, j]
            if kk == KB - 1 or k == n_samples - 1:
                _flush(W, OUTB, kk + 1, out, b, nl, k0, cols, scale)
                k0 = k + 1
            if k == n_samples - 1:
                break
            # --- the interval: twitch decay factors of each lane's step (exp only off the usual steps)
            nmax = 0.0
            anyev = False
            for j in range(nl):
                if W[HASEVr, j] != 0.0:
                    anyev = True
                    W[HAr, j] = 0.0
                    W[QAr, j] = 1.0
                    W[QBr, j] = 1.0
                elif W[NSKr, j] == W[NSUBr, j]:
                    W[HAr, j] = W[HSr, j]
                    W[QAr, j] = W[Q1r, j]
                    W[QBr, j] = W[Q2r, j]
                    nmax = max(nmax, W[NSKr, j])
                else:
                    W[HAr, j] = W[HSFr, j]
                    W[QAr, j] = W[Q1Fr, j]
                    W[QBr, j] = W[Q2Fr, j]
                    nmax = max(nmax, W[NSKr, j])
            # --- the vector path: every lane without an inner event, its own step count
            for s in range(int(nmax)):
                for j in range(nl):
                    on = s < W[NSKr, j]
                    hs = W[HAr, j] if on else 0.0
                    q1 = W[QAr, j] if on else 1.0
                    q2 = W[QBr, j] if on else 1.0
                    d = rk4_step(W[X1, j], W[V1, j], W[X2, j], W[V2, j], W[X3, j], W[V3, j], W[LP, j], hs, W[E1, j],
                             W[E2, j], q1, q2, W[FVHr, j], W[FREEr, j], W[EFr, j], _c(W, j), has_fl, has_spindle,
                             has_stop)
                    W[X1, j] += d[0]
                    W[V1, j] += d[1]
                    W[X2, j] += d[2]
                    W[V2, j] += d[3]
                    W[X3, j] += d[4]
                    W[V3, j] += d[5]
                    W[LP, j] += d[6]
                    W[WCE, j] += d[7]
                    W[WLD, j] += d[8]
                    W[DPE, j] += d[9]
                    W[DPO, j] += d[10]
                    W[E1, j] *= q1 * q1
                    W[E2, j] *= q2 * q2
            # --- the scalar path: lanes with a stimulus or the release inside the interval
            if anyev:
                for j in range(nl):
                    if W[HASEVr, j] != 0.0:
                        _event_interval(W, j, t, t_end, dt, single_twitch, integrated_phase, end_mode, has_fl,
                                        has_spindle, has_stop)
            for j in range(nl):
                W[PHIPr, j] = W[PHIEr, j]
                W[SINCEr, j] += 1.0
        for j in range(nl):
            if W[STATr, j] != 0.0:
                status[b + j] = STATUS_DIVERGED
                fail_time[b + j] = W[FAILr, j]
                out[b + j, :, int(W[FAILKr, j]):] = np.nan
