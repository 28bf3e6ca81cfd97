"""The lanes' scalar paths (:mod:`musclepipe.numerics.lanes`): loading a run into a lane, one
lane's steps with the full fl lookup, the redo of an interval whose CE length left the held fl
piece, and an interval with a stimulus or the release inside it (docs/spec.md §2, §4, §8)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from musclepipe.numerics.kernel import Held, Twitch, rk4_step
from musclepipe.numerics.layout import COPY_SOURCE, NC, NMECH, ROW, C0
from musclepipe.numerics.parts import _SNAP, END_HELD, fl_segment
from musclepipe.numerics.statecode import consts_of, energy_plus, energy_rows, lane_consts, mech_of, mech_plus, store
from musclepipe.numerics.working import at


@njit(cache=True, error_model="numpy", forceinline=True)
def held_piece(W, j):
    """Lane j's held fl piece (:func:`musclepipe.numerics.parts.fl_segment`'s 7 numbers)."""
    return (W[at(ROW.fl_a, j)], W[at(ROW.fl_k, j)], W[at(ROW.fl_o, j)], W[at(ROW.fl_lo, j)], W[at(ROW.fl_d, j)],
            W[at(ROW.fl_start, j)], W[at(ROW.fl_end, j)])


@njit(cache=True, error_model="numpy")
def fl_pick(W, j, geo):
    """Hold the fl piece of lane j's present CE length (for the next vector steps)."""
    seg = fl_segment((W[at(ROW.x2, j)] - W[at(ROW.x1, j)]) * W[at(ROW.c_inv_lo, j)], W, j, geo)
    (W[at(ROW.fl_a, j)], W[at(ROW.fl_k, j)], W[at(ROW.fl_o, j)], W[at(ROW.fl_lo, j)], W[at(ROW.fl_d, j)],
     W[at(ROW.fl_start, j)], W[at(ROW.fl_end, j)]) = seg


@njit(cache=True, error_model="numpy", forceinline=True)
def _q(W, j, hs):
    """The twitch decay exp(-hs / (2 tau)) per half step: precomputed for the two usual steps."""
    if hs == W[at(ROW.hs, j)]:
        return W[at(ROW.q1, j)], W[at(ROW.q2, j)]
    if hs == W[at(ROW.hsf, j)]:
        return W[at(ROW.q1f, j)], W[at(ROW.q2f, j)]
    return math.exp(-0.5 * hs / W[at(ROW.t1, j)]), math.exp(-0.5 * hs / W[at(ROW.t2, j)])


@njit(cache=True, error_model="numpy", forceinline=True)
def usual_step(W, j, nsk):
    """The RK4 step of a whole interval in nsk steps: the usual one or the finer one."""
    return W[at(ROW.hs, j)] if nsk == W[at(ROW.nsub, j)] else W[at(ROW.hsf, j)]


@njit(cache=True, error_model="numpy", forceinline=True)
def held_of(W, j):
    """Lane j's inputs held over the interval (:class:`musclepipe.numerics.kernel.Held`)."""
    return Held(W[at(ROW.fvh, j)], W[at(ROW.free, j)], W[at(ROW.ef, j)], W[at(ROW.exc, j)])


@njit(cache=True, error_model="numpy")
def advance_lane(W, j, hs, n_steps, parts, geo):
    """n_steps RK4 steps of length hs for lane j alone, fl by the full lookup."""
    q1, q2 = _q(W, j, hs)
    c = lane_consts(W, j)
    u = held_of(W, j)
    fl_src = (W, j, geo)
    e1 = W[at(ROW.e1, j)]
    e2 = W[at(ROW.e2, j)]
    s = mech_of(W, j)
    w = energy_rows(W, j)
    for _ in range(n_steps):
        d = rk4_step(s, Twitch(hs, e1, e2, q1, q2), u, c, parts, fl_src)
        s = mech_plus(s, d)
        w = energy_plus(w, d)
        e1 *= q1 * q1
        e2 *= q2 * q2
    store(W, j, s, w)
    W[at(ROW.e1, j)] = e1
    W[at(ROW.e2, j)] = e2


@njit(cache=True, error_model="numpy")
def exact_interval(W, j, saved, parts, geo):
    """Lane j's interval again from its saved state (the first ``saved`` state rows and the
    twitch exponentials: what the vector steps change), fl by the full lookup (its CE length
    left the piece held for the vector steps); then the piece of its new length is held."""
    for i in range(saved):
        W[at(ROW.x1 + i, j)] = W[at(ROW.saved_x1 + i, j)]
    W[at(ROW.e1, j)] = W[at(ROW.saved_e1, j)]
    W[at(ROW.e2, j)] = W[at(ROW.saved_e2, j)]
    nsk = W[at(ROW.nsk, j)]
    advance_lane(W, j, usual_step(W, j, nsk), int(nsk), parts, geo)
    fl_pick(W, j, geo)


@njit(cache=True, error_model="numpy")
def event_interval(W, j, t, t_end, dt, parts, proto, geo):
    """Lane j over [t, t_end] with a stimulus or the release inside: the interval is cut there
    (each piece gets the steps of its share of the interval), the event applied, and so on."""
    phi_a = W[at(ROW.phia, j)]
    phi_e = W[at(ROW.phie, j)]
    F = W[at(ROW.F, j)]
    ta = t
    nsk = W[at(ROW.nsk, j)]
    n = math.floor(phi_a) + 1.0
    trel = W[at(ROW.trel, j)]
    released = W[at(ROW.rel, j)] != 0.0
    held = proto.end_mode == END_HELD
    while True:
        tn = t_end
        is_stim = False
        if not proto.single_twitch and n < phi_e:
            tn = t + (n - phi_a) / F if proto.integrated_phase else n / F
            is_stim = True
        is_rel = False
        if held and not released and ta + _SNAP * dt < trel < tn - _SNAP * dt:
            tn = trel
            is_stim = False
            is_rel = True
        if tn >= t_end:
            break
        steps = max(1, int(math.ceil(nsk * (tn - ta) / dt - 1e-9)))
        advance_lane(W, j, (tn - ta) / steps, steps, parts, geo)
        ta = tn
        if is_stim:
            W[at(ROW.since, j)] = 0.0
            nsk = W[at(ROW.nfine, j)]
            W[at(ROW.nstim, j)] += 1.0
            n += 1.0
            W[at(ROW.e1, j)] = 1.0
            W[at(ROW.e2, j)] = 1.0
        if is_rel or (held and not released and trel <= ta + _SNAP * dt):
            released = True
            W[at(ROW.rel, j)] = 1.0
            W[at(ROW.free, j)] = 1.0
    if ta == t:
        advance_lane(W, j, usual_step(W, j, nsk), int(nsk), parts, geo)
    else:
        steps = max(1, int(math.ceil(nsk * (t_end - ta) / dt - 1e-9)))
        advance_lane(W, j, (t_end - ta) / steps, steps, parts, geo)


@njit(cache=True, error_model="numpy")
def load_lane(W, j, r, init, runs, tabs, geo):
    """Lane j of W := run r's initial state, constants and tables; init = prologue's (P, S, D,
    E, e0), runs: the per-run arrays (:class:`~musclepipe.numerics.layout.Runs`), tabs: the
    tables (:class:`musclepipe.numerics.tables.Tables`), copied to the rows geo gives."""
    P, S, D, E, e0 = init
    c = consts_of(P, D, r)
    for i in range(NMECH):
        W[at(ROW.x1 + i, j)] = S[i, r]
    W[at(ROW.e1, j)] = E[0, r]
    W[at(ROW.e2, j)] = E[1, r]
    for i in range(NC):
        W[at(C0 + i, j)] = c[i]
    for i in range(COPY_SOURCE.shape[0]):  # layout.LANE_COPIES
        src, row, lane_row = COPY_SOURCE[i, 0], COPY_SOURCE[i, 1], COPY_SOURCE[i, 2]
        W[at(lane_row, j)] = P[row, r] if src == 0 else D[row, r]
    W[at(ROW.nsub, j)] = runs.n_sub[r]
    W[at(ROW.nfine, j)] = runs.n_fine[r]
    W[at(ROW.fine, j)] = runs.fine[r]
    W[at(ROW.f0, j)] = runs.frequency[r]
    W[at(ROW.ef, j)] = runs.load[r]
    W[at(ROW.e0, j)] = e0[r]
    W[at(ROW.run, j)] = r
    W[at(ROW.fl_n, j)] = tabs.fl_n[r]
    W[at(ROW.fl_x0, j)] = tabs.fl_bounds[r, 0]
    W[at(ROW.fl_xn, j)] = tabs.fl_bounds[r, 1]
    W[at(ROW.fv_n, j)] = tabs.fv_n[r]
    for f in range(tabs.fl.shape[1]):
        for q in range(tabs.fl.shape[2]):
            W[at(geo.fl0 + f * geo.fl_stride + q, j)] = tabs.fl[r, f, q]
    for f in range(tabs.fv.shape[1]):
        for q in range(tabs.fv.shape[2]):
            W[at(geo.fv0 + f * geo.fv_stride + q, j)] = tabs.fv[r, f, q]
    W[at(ROW.fv_lo, j)] = np.inf  # no fv node pair held yet: the first sample picks one
    W[at(ROW.fv_hi, j)] = -np.inf
    fl_pick(W, j, geo)
    W[at(ROW.failk, j)] = runs.n_samples
