"""The kernel's driver: runs of one model advanced over the sample hits LANES at a time, so that
the CPU's vector units carry several runs at once.  Every run, in a batch or alone
(:func:`musclepipe.simulate` is a batch of one), goes through :func:`run_lanes`.

Semantics (docs/spec.md §4, :mod:`musclepipe.numerics.kernel`): at each sample hit the CE velocity (and the
spindle SE velocity) enters its moving-average filter, fv and the Ia rate are evaluated and
held, a stimulus on the hit resets the twitch, the sample is recorded; then the mechanics is
integrated over the interval with RK4, split exactly at a stimulus or the release inside it.

Layout, and why (each point found with ``perf`` and LLVM's vectoriser remarks on the compiled
code; see the README's Speed section):

* Everything a run needs in the loops (state, twitch exponentials, the constants of
  :data:`musclepipe.numerics.layout.CONSTS`, held inputs, the filter rings) lives in one local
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
  pair (:func:`musclepipe.numerics.parts.fl_segment`), which gives the same number as the full lookup
  while the CE length stays between those nodes; a lane whose CE length left them during the
  interval is put back, redone with the full lookup and given the pair of its new length
  (:func:`musclepipe.numerics.lane_paths.exact_interval`).  The full lookup is a chain of selects in each of the four
  stages, dearer than the rest of a stage.  fv is held the same way across samples (:func:`musclepipe.numerics.parts.fv_held`, :func:`~musclepipe.numerics.parts.fv_pick`).
* The sample's outputs go, for a run alone, straight to its rows; for a block, through a small
  output block (some samples of the kept columns) that is flushed to each run's rows.
* An interval in which a lane has a stimulus or its release *inside* it (not on a sample hit)
  is done for that lane alone by the scalar event loop :func:`musclepipe.numerics.lane_paths.event_interval`.
* So every lane performs exactly the operations of a run alone, in the same order: a run's
  numbers do not depend on its neighbours (tested bit for bit).

The runs of one call share ``filter_period`` and ``filter_taps`` (one sample clock, one filter
slot); :func:`musclepipe.numerics.solve.simulate_batch` groups them so.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from musclepipe.numerics.kernel import OFF, ON, STATUS_DIVERGED, STATUS_OK, Twitch, prologue, rk4_step
from musclepipe.numerics.lane_paths import event_interval, exact_interval, fl_pick, held_of, held_piece, load_lane
from musclepipe.numerics.layout import (NCOL, NEEDS_ENERGY, NEEDS_FL, NFIX, NSTATE, PAR, ROW, Output, Parts, Protocol, Runs,
                                        Span)
from musclepipe.numerics.output import flush, gather, gather_alone
from musclepipe.numerics.parts import (_SNAP, END_HELD, end_state, excitation_at, fl_full, fl_held, fv_held, fv_pick, ia_rate,
                                       spindle)
from musclepipe.numerics.statecode import add_increments, checksum, lane_consts, mech_of, mech_rows, save_lane
from musclepipe.numerics.working import LANES, at, geometry, working_length

__all__ = ["LANES", "Output", "Parts", "Protocol", "Runs", "Span", "run_lanes", "working_length"]

#: The output block: samples of the kept columns buffered before a flush to each lane's rows.
#: A flush writes one segment of every lane's row of every kept column, and each segment costs
#: a fixed overhead beside its bytes, so the segments grow with the number of rows (KB_PER_COLUMN
#: samples per kept column, at least 32), while the block stays within KB_BYTES (in the L2
#: cache).  Fewer, longer segments make the many-column batches faster and leave the 2-column one
#: as it is (``python benchmarks/ab_revisions.py``; docs/performance.md).
KB_PER_COLUMN = 32

#: status of every run of a call that was asked to stop (Output.stop) before it finished
STATUS_STOPPED = 2
KB_BYTES = 512 << 10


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
def _vector_steps(W, nl, nmax, parts, energy_t):
    """nmax RK4 steps of every lane without an inner event (h = 0 past a lane's own count).  fl
    on the piece held in the fl rows; fl_left records a lane whose CE length left it.  The work
    and dissipation states are integrated only if ``energy_t`` is :data:`musclepipe.numerics.kernel.ON`
    (a compile-time part, like fl and the spindle: without it their code is not there)."""
    has_fl = len(parts.fl) > 0
    for s in range(nmax):
        for j in range(nl):
            on = s < W[at(ROW.nsk, j)]
            ha, qa, qb = W[at(ROW.ha, j)], W[at(ROW.qa, j)], W[at(ROW.qb, j)]
            hs = ha if on else 0.0
            q1 = qa if on else 1.0
            q2 = qb if on else 1.0
            d = rk4_step(mech_of(W, j), Twitch(hs, W[at(ROW.e1, j)], W[at(ROW.e2, j)], q1, q2),
                         held_of(W, j), lane_consts(W, j), parts, held_piece(W, j))
            add_increments(W, j, d, parts, energy_t)
            W[at(ROW.e1, j)] *= q1 * q1
            W[at(ROW.e2, j)] *= q2 * q2
            if has_fl:
                W[at(ROW.fl_left, j)] = max(W[at(ROW.fl_left, j)], d[NSTATE])


@njit(cache=True, error_model="numpy", forceinline=True)
def _spindle_hit(W, nl, parts, ring, taps):
    """Sample hit, part 1: the spindle chain (its own loop: it has branches), its SE velocity
    into its filter ring (slot ``ring``)."""
    for j in range(nl):
        L = W[at(ROW.x2, j)] - W[at(ROW.x1, j)]
        Ldot = W[at(ROW.v2, j)] - W[at(ROW.v1, j)]
        ts, _, _, _, ls, lsd = spindle(L, Ldot, W[at(ROW.lp, j)], lane_consts(W, j), parts.stop)
        W[at(ROW.ts, j)] = ts
        W[at(ROW.ls, j)] = ls
        W[at(ROW.lsd, j)] = lsd
    for j in range(nl):
        W[at(ROW.olds, j)] = W[at(ring, j)]
        W[at(ring, j)] = W[at(ROW.lsd, j)]
        ss = W[at(ROW.sums, j)] + (W[at(ROW.lsd, j)] - W[at(ROW.olds, j)])
        W[at(ROW.sums, j)] = ss
        W[at(ROW.vsf, j)] = ss / taps


@njit(cache=True, error_model="numpy", forceinline=True)
def _hit(W, nl, k, dt, taps, parts, proto):
    """Sample hit k, part 4: one loop of selects (vectorised): end condition, moving average,
    held fv, stimulus at the hit, divergence, the plan of the interval."""
    t = k * dt
    t_end = (k + 1) * dt
    first = k == 0
    held = proto.end_mode == END_HELD
    single_twitch = proto.single_twitch
    integrated_phase = proto.integrated_phase
    for j in range(nl):
        trel = W[at(ROW.trel, j)]
        rel, free = end_state(proto.end_mode, W[at(ROW.rel, j)], t, trel, dt)
        W[at(ROW.rel, j)] = rel
        W[at(ROW.free, j)] = free
        vce = W[at(ROW.vce, j)]
        sv = W[at(ROW.sumv, j)] + (vce - W[at(ROW.oldv, j)])
        W[at(ROW.sumv, j)] = sv
        vf = sv / taps
        fvh = 1.0
        if parts.fv:
            fvh, bad = fv_held(vf * 100.0, W, j)
            W[at(ROW.fv_bad, j)] = 1.0 if bad else 0.0
        W[at(ROW.vf, j)] = vf
        W[at(ROW.fvh, j)] = fvh
        F = W[at(ROW.f0, j)] + W[at(ROW.ia, j)]
        W[at(ROW.F, j)] = F
        pe = W[at(ROW.phie, j)]  # the phase at the end of the last interval
        phi_a = pe if integrated_phase else _snap(F * t)
        stim = first | ((not single_twitch) & ((pe == math.floor(pe)) | (_negative(pe) & (not _negative(phi_a)))))
        since, nst, e1, e2 = W[at(ROW.since, j)], W[at(ROW.nstim, j)], W[at(ROW.e1, j)], W[at(ROW.e2, j)]
        since = 0.0 if stim else since + 1.0  # intervals since the last stimulus
        nst = nst + 1.0 if stim else nst
        e1 = 1.0 if stim else e1
        e2 = 1.0 if stim else e2
        W[at(ROW.since, j)] = since
        W[at(ROW.nstim, j)] = nst
        W[at(ROW.e1, j)] = e1
        W[at(ROW.e2, j)] = e2
        if len(parts.fl) > 0:
            W[at(ROW.fl_left, j)] = 0.0
        check = checksum(W, j)
        stat, failt, failk = W[at(ROW.stat, j)], W[at(ROW.fail, j)], W[at(ROW.failk, j)]
        bad = (not math.isfinite(check)) & (stat == 0.0)
        W[at(ROW.stat, j)] = 1.0 if bad else stat
        W[at(ROW.fail, j)] = t if bad else failt
        W[at(ROW.failk, j)] = k if bad else failk
        phi_e = _snap(phi_a + F * dt) if integrated_phase else _snap(F * t_end)
        W[at(ROW.phia, j)] = phi_a
        W[at(ROW.phie, j)] = phi_e
        nfine, nsub, fine = W[at(ROW.nfine, j)], W[at(ROW.nsub, j)], W[at(ROW.fine, j)]
        nsk = nfine if since < fine else nsub
        W[at(ROW.nsk, j)] = nsk
        n = math.floor(phi_a) + 1.0
        ev = ((not single_twitch) & (n < phi_e)) | (held & (rel == 0.0) & (t + _SNAP * dt < trel)
                                                    & (trel < t_end - _SNAP * dt))
        W[at(ROW.hasev, j)] = 1.0 if ev else 0.0
        # the twitch decay factors of the lane's step (precomputed for its two usual steps)
        usual = nsk == nsub
        hs, hsf, q1, q1f, q2, q2f = (W[at(ROW.hs, j)], W[at(ROW.hsf, j)], W[at(ROW.q1, j)], W[at(ROW.q1f, j)],
                                     W[at(ROW.q2, j)], W[at(ROW.q2f, j)])
        W[at(ROW.ha, j)] = 0.0 if ev else (hs if usual else hsf)
        W[at(ROW.qa, j)] = 1.0 if ev else (q1 if usual else q1f)
        W[at(ROW.qb, j)] = 1.0 if ev else (q2 if usual else q2f)


@njit(cache=True, error_model="numpy", nogil=True)  # nogil: a watching thread keeps signals live
def run_lanes(P, runs, tabs, parts, proto, outp, span):
    """Simulate R runs of one model over the sample hits k_begin <= k < k_end of
    :class:`~musclepipe.numerics.layout.Span` ``span`` (t = k * filter_period) of their
    runs.n_samples; ``Span(0, runs.n_samples, W, ring)`` is the whole run.

    P (len(PARAMETERS), R) parameters (:data:`musclepipe.numerics.layout.PAR`); runs:
    :class:`~musclepipe.numerics.layout.Runs` (n_fine steps in the first ``fine`` intervals after
    a stimulus: the CE force jumps there and excites the fast damper mode, see
    :func:`musclepipe.numerics.solve.fine_window`); tabs: the fv/fl tables
    (:class:`musclepipe.numerics.tables.Tables`); parts: :class:`~musclepipe.numerics.layout.Parts`;
    proto: :class:`~musclepipe.numerics.layout.Protocol`; outp:
    :class:`~musclepipe.numerics.layout.Output`.  Writes out (R, len(cols), k_end - k_begin) = each
    kept column * scale (the sample times, k * filter_period, are not written: the DataFrame shares
    one array of them); status[r] = 1 and fail_time[r] when run r diverged (its samples from
    then on are NaN); every status is STATUS_STOPPED when outp.stop[0] was set during the
    call (the call returns at the next sample hit).  All runs share filter_period and
    filter_taps.  A span that starts past 0 resumes the state that the call before left in
    span.W and span.ring (one block: R <= LANES; the caller checks); the samples are the same,
    bit for bit, however the run is cut (tested).
    """
    has_fl = len(parts.fl) > 0
    cols, scale, out, status, fail_time, stop, last_cols, last_scale, last = outp
    n_samples = runs.n_samples
    k_begin, k_end, W, cursor = span
    n_out = k_end - k_begin  # samples per row of out
    R = P.shape[1]
    S, D, E, e0 = prologue(P, runs.n_sub, runs.n_fine, parts)
    init = (P, S, D, E, e0)
    taps = int(P[PAR.filter_taps, 0])
    dt = P[PAR.filter_period, 0]
    BUFV = NFIX
    BUFS = NFIX + taps
    geo = geometry(taps, tabs)
    ncols = cols.shape[0]
    nlast = last_cols.shape[0]
    need_energy = False  # the work, dissipation and energy columns need the energy states
    need_fl = False  # the CE force and fl columns need fl at the sample hit
    for ci in range(ncols):
        need_energy = need_energy or NEEDS_ENERGY[cols[ci]]
        need_fl = need_fl or (has_fl and NEEDS_FL[cols[ci]])
    for ci in range(nlast):
        need_energy = need_energy or NEEDS_ENERGY[last_cols[ci]]
        need_fl = need_fl or (has_fl and NEEDS_FL[last_cols[ci]])
    # the leading state rows the vector steps change (with the energy terms when they are integrated)
    saved = NSTATE if need_energy else mech_rows(parts)
    kb = max(32, min(KB_PER_COLUMN * ncols, KB_BYTES // (8 * LANES * max(1, ncols))))  # samples per flush
    # the output block: the kept columns of kb samples (and room for the last-sample columns);
    # a run alone's every column of one sample (gather_alone)
    B = np.zeros((max(nlast, NCOL) if R == 1 else max(kb * max(1, ncols), nlast, NCOL)) * LANES)
    flat = out.reshape(-1)  # flat unsigned indices: unit-stride stores, not scatters
    for r in range(R):
        status[r] = STATUS_OK
        fail_time[r] = np.nan
    for b in range(0, R, LANES):
        nl = min(LANES, R - b)  # lanes holding a run of this block (the loops run over these)
        if k_begin == 0:  # a fresh start; else the state the last call left (one block)
            W[:] = 0.0
            for j in range(nl):
                load_lane(W, j, b + j, init, runs, tabs, geo)
            cursor[0] = 0
        sl = cursor[0]
        k0 = k_begin
        for k in range(k_begin, k_end):
            if stop[0] != 0:  # asked to stop (a signal in the caller's thread): no run is complete
                for r in range(R):
                    status[r] = STATUS_STOPPED
                return
            t = k * dt
            t_end = (k + 1) * dt
            # --- sample hit, part 1: the spindle chain and its filter
            if len(parts.spindle) > 0:
                _spindle_hit(W, nl, parts, BUFS + sl, taps)
            # --- part 2: the CE velocity into its filter ring (one slot for all lanes)
            for j in range(nl):
                W[at(ROW.vce, j)] = -(W[at(ROW.v2, j)] - W[at(ROW.v1, j)])
            ring = at(BUFV + sl, 0)  # a run-time row: flat loops, one overlap check each
            for j in range(np.uint64(nl)):
                W[at(ROW.oldv, 0) + j] = W[ring + j]
            for j in range(np.uint64(nl)):
                W[ring + j] = W[at(ROW.vce, 0) + j]
            sl = sl + 1 if sl + 1 < taps else 0
            # --- part 3: the Ia rate (a pow: scalar)
            if parts.reflex:
                for j in range(nl):
                    W[at(ROW.ia, j)] = ia_rate(W[at(ROW.ls, j)], W[at(ROW.vsf, j)], W, j)
            # --- the excitation at the hit, held over the interval (a search: scalar)
            if len(parts.activation) > 0:
                for j in range(nl):
                    u, i = excitation_at(t, runs.exc_t[b + j], runs.exc_u[b + j], runs.exc_n[b + j],
                                         int(W[at(ROW.exc_i, j)]))
                    W[at(ROW.exc, j)] = u
                    W[at(ROW.exc_i, j)] = i
            # --- part 4: end condition, filter, held fv, stimulus, divergence, plan
            _hit(W, nl, k, dt, taps, parts, proto)
            # --- lanes whose filtered velocity left the held fv node pair: pick the pair again
            if parts.fv:
                anybad = False
                for j in range(nl):
                    anybad |= W[at(ROW.fv_bad, j)] != 0.0
                if anybad:
                    for j in range(nl):
                        if W[at(ROW.fv_bad, j)] != 0.0:
                            W[at(ROW.fvh, j)] = fv_pick(W[at(ROW.vf, j)] * 100.0, W, j, geo)
            # integer and boolean reductions: LLVM vectorises those (a float sum it must not reorder)
            nmax = 0  # the most steps a lane without an inner event takes in this interval
            anyev = False  # a lane with one
            for j in range(nl):
                ev = W[at(ROW.hasev, j)] != 0.0
                nmax = max(nmax, 0 if ev else int(W[at(ROW.nsk, j)]))
                anyev |= ev
            if need_fl:
                # fl at the hit on the held piece (the same number as the full lookup while the
                # CE length is on it), the full lookup in a loop of its own for the lanes off it:
                # a call of it in every lane's loop keeps W's reference count around it (two
                # atomic operations a sample).  A lane off the piece is marked in fl_left, which
                # the first RK4 stage, at this same CE length, would set anyway.
                anyleft = False
                for j in range(nl):
                    r = (W[at(ROW.x2, j)] - W[at(ROW.x1, j)]) * W[at(ROW.c_inv_lo, j)]
                    flv, left = fl_held(r, held_piece(W, j))
                    W[at(ROW.flv, j)] = flv
                    W[at(ROW.fl_left, j)] = left
                    anyleft |= left != 0.0
                if anyleft:
                    for j in range(nl):
                        if W[at(ROW.fl_left, j)] != 0.0:
                            W[at(ROW.flv, j)] = fl_full((W[at(ROW.x2, j)] - W[at(ROW.x1, j)]) * W[at(ROW.c_inv_lo, j)],
                                                        W, j, geo)
            # --- the sample's kept columns (only those are computed) into the output block,
            # flushed every kb samples (the transposition to each lane's rows is then done in
            # the cache)
            if nl == 1 and ncols > 0:  # straight to the run's rows
                gather_alone(W, B, parts)
                for ci in range(ncols):
                    flat[np.uint64((b * ncols + ci) * n_out + (k - k_begin))] = B[at(cols[ci], 0)] * scale[ci]
            elif ncols > 0:
                kk = k - k0
                for ci in range(ncols):
                    gather(W, nl, cols[ci], B, kk * ncols + ci, parts)
                if kk == kb - 1 or k == k_end - 1:  # the span's last sample: nothing left in B
                    flush(B, kk + 1, flat, n_out, b, nl, k0 - k_begin, scale)
                    k0 = k + 1
            if k == n_samples - 1:
                # the last-sample columns, through the block (flushed above): the same numbers
                # as those columns' last sample in out
                for ci in range(nlast):
                    gather(W, nl, last_cols[ci], B, ci, parts)
                for j in range(nl):
                    for ci in range(nlast):
                        last[b + j, ci] = B[at(ci, j)] * last_scale[ci]
                break
            # --- the vector path: every lane without an inner event, its own step count
            if has_fl and nl == 1:  # a run alone: its lane's entries only
                save_lane(W, 0)
            elif has_fl:
                for i in range(np.uint64(saved * LANES)):
                    W[at(ROW.saved_x1, 0) + i] = W[at(ROW.x1, 0) + i]
                for i in range(np.uint64(2 * LANES)):
                    W[at(ROW.saved_e1, 0) + i] = W[at(ROW.e1, 0) + i]
            if need_energy:
                _vector_steps(W, nl, nmax, parts, ON)
            else:
                _vector_steps(W, nl, nmax, parts, OFF)
            # --- the scalar paths: lanes whose CE length left the held fl piece, and lanes
            # with a stimulus or the release inside the interval
            if has_fl:
                left = False
                for j in range(nl):
                    left |= (W[at(ROW.fl_left, j)] != 0.0) & (W[at(ROW.hasev, j)] == 0.0)
                if left:
                    for j in range(nl):
                        if W[at(ROW.fl_left, j)] != 0.0 and W[at(ROW.hasev, j)] == 0.0:
                            exact_interval(W, j, saved, parts, geo)
            if anyev:
                for j in range(nl):
                    if W[at(ROW.hasev, j)] != 0.0:
                        event_interval(W, j, t, t_end, dt, parts, proto, geo)
                        if has_fl:
                            fl_pick(W, j, geo)
        cursor[0] = sl
        for j in range(nl):
            if W[at(ROW.stat, j)] != 0.0:
                status[b + j] = STATUS_DIVERGED
                fail_time[b + j] = W[at(ROW.fail, j)]
                out[b + j, :, max(0, int(W[at(ROW.failk, j)]) - k_begin):] = np.nan
                last[b + j, :] = np.nan
