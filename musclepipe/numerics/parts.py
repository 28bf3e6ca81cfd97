"""The model's parts as small compiled functions (docs/spec.md §2-§7): fl (full and on a held piece), fv
(on a held node pair, and the pick of a pair), the massless spindle chain with the hard stop,
the Ia rate of the reflex and the end condition.

Each has a fixed signature: a part reads its inputs and its constants (:class:`Consts` ``c``,
or lane j's rows of the working array ``W``, where its tables from
:mod:`musclepipe.numerics.tables` lie at the rows ``geo`` gives: :class:`~musclepipe.numerics.layout.Geometry`)
and returns numbers; none writes state except the two picks, which hold a piece for the lanes'
step loop (:mod:`musclepipe.numerics.lanes`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from musclepipe.numerics.layout import FL_FIELDS, FV_FIELDS, ROW
from musclepipe.numerics.working import at

END_FIXED, END_FREE, END_HELD = 0, 1, 2
_SNAP = 1e-9


# --- fl (Fig. 4.29; pieces: musclepipe.numerics.tables, copied into lane j's rows of W) -------
@njit(cache=True, error_model="numpy", forceinline=True)
def _fl(W, j, geo, field, i):
    """Field ``field`` (FL_FIELDS) of lane j's fl piece i."""
    return W[at(geo.fl0 + field * geo.fl_stride + i, j)]


@njit(cache=True, error_model="numpy", forceinline=True)
def _fl_piece(r, W, j, geo):
    """The fl piece of ratio r: the last of lane j's pieces whose start <= r (piece 0 if none)."""
    i = 0
    for q in range(1, int(W[at(ROW.fl_n, j)])):
        i = q if r >= _fl(W, j, geo, FL_FIELDS.start, q) else i
    return i


@njit(cache=True, error_model="numpy", forceinline=True)
def fl_full(r, W, j, geo):
    """fl at ratio r from lane j's table, 0 outside its first and last node."""
    if r < W[at(ROW.fl_x0, j)] or r > W[at(ROW.fl_xn, j)]:
        return 0.0
    i = _fl_piece(r, W, j, geo)
    s = min((r - _fl(W, j, geo, FL_FIELDS.a, i)) * _fl(W, j, geo, FL_FIELDS.k, i), _fl(W, j, geo, FL_FIELDS.cap, i))
    return _fl(W, j, geo, FL_FIELDS.lo, i) + (s - _fl(W, j, geo, FL_FIELDS.o, i)) * _fl(W, j, geo, FL_FIELDS.d, i)


@njit(cache=True, error_model="numpy", forceinline=True)
def fl_segment(r, W, j, geo):
    """The piece of fl that holds at ratio r, for the lanes' step loop: (a, k, o, lo, d, start,
    end), on which fl(r') = lo + ((r' - a) k - o) d = fl_full(r') for every r' in [start, end)
    (on the thesis tables the clamped end [7.999999999, 8] of s is a range of its own, never
    held: the full lookup does it).  Outside the table: the zero pieces below its first node
    and above its last."""
    x0, xn = W[at(ROW.fl_x0, j)], W[at(ROW.fl_xn, j)]
    if r < x0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, -math.inf, x0
    if r > xn:
        return 0.0, 0.0, 0.0, 0.0, 0.0, np.nextafter(xn, math.inf), math.inf
    i = _fl_piece(r, W, j, geo)
    return (_fl(W, j, geo, FL_FIELDS.a, i), _fl(W, j, geo, FL_FIELDS.k, i), _fl(W, j, geo, FL_FIELDS.o, i),
            _fl(W, j, geo, FL_FIELDS.lo, i), _fl(W, j, geo, FL_FIELDS.d, i), _fl(W, j, geo, FL_FIELDS.start, i),
            _fl(W, j, geo, FL_FIELDS.start, i + 1))


@njit(cache=True, error_model="numpy", forceinline=True)
def fl_held(r, seg):
    """fl on a held piece seg = fl_segment(...) (of an earlier CE length): bit for bit fl_full
    while r stays in [start, end).  Returns (fl, 1.0 if r left that range else 0.0); the caller
    redoes such an interval with fl_full (:func:`musclepipe.numerics.lane_paths.exact_interval`)."""
    a, k, o, lo, d, start, end = seg
    left = (r < start) | (r >= end)
    return lo + ((r - a) * k - o) * d, (1.0 if left else 0.0)


# --- fv (§4.3.2.2: Interp-Extrap on the filtered CE velocity, cm/s) ---------------------------
@njit(cache=True, error_model="numpy", forceinline=True)
def fv_held(v, W, j):
    """fv(v) on lane j's node pair held from the last sample (the filtered velocity crosses a
    node rarely): y0 + (v - x0) (y1 - y0) / (x1 - x0).  Returns (fv, v outside the pair's range)."""
    x0 = W[at(ROW.fv_x0, j)]
    y0 = W[at(ROW.fv_y0, j)]
    x1 = W[at(ROW.fv_x1, j)]
    y1 = W[at(ROW.fv_y1, j)]
    inside = (v >= W[at(ROW.fv_lo, j)]) & (v < W[at(ROW.fv_hi, j)])
    return y0 + (v - x0) * (y1 - y0) / (x1 - x0), not inside


@njit(cache=True, error_model="numpy", forceinline=True)
def _fv(W, j, geo, field, q):
    """Field ``field`` (FV_FIELDS) of lane j's fv node q."""
    return W[at(geo.fv0 + field * geo.fv_stride + q, j)]


@njit(cache=True, error_model="numpy")
def fv_pick(v, W, j, geo):
    """Hold the node pair i of lane j's fv table whose range [start_i, start_i+1) holds v: the
    last pair with start_i <= v (pair 0 if none, as for NaN); returns fv(v) on it."""
    i = 0
    for q in range(1, int(W[at(ROW.fv_n, j)]) - 1):
        if v >= _fv(W, j, geo, FV_FIELDS.start, q):
            i = q
    W[at(ROW.fv_x0, j)] = _fv(W, j, geo, FV_FIELDS.x, i)
    W[at(ROW.fv_y0, j)] = _fv(W, j, geo, FV_FIELDS.y, i)
    W[at(ROW.fv_x1, j)] = _fv(W, j, geo, FV_FIELDS.x, i + 1)
    W[at(ROW.fv_y1, j)] = _fv(W, j, geo, FV_FIELDS.y, i + 1)
    W[at(ROW.fv_lo, j)] = _fv(W, j, geo, FV_FIELDS.start, i)
    W[at(ROW.fv_hi, j)] = _fv(W, j, geo, FV_FIELDS.start, i + 1)
    return fv_held(v, W, j)[0]


# --- the spindle chain with the hard stop (docs/spec.md §6, §4.3.2.8) ----------------------------------
@njit(cache=True, error_model="numpy", forceinline=True)
def spindle(L, Ldot, lp, c, has_stop):
    """Massless spindle chain between Body1 and Body2 (docs/spec.md §6).

    Tissue springs, pole (spring + damper) and SE carry one tension T; with the hard stop
    (Model 8) the SE never gets shorter than ``lstop``.  Returns (T, d lp/dt of the state, pole
    length, pole velocity, SE length, SE velocity).
    """
    kt2, csp, kss, kp, bp = c.kt2, c.csp, c.kss, c.kp, c.bp
    lp0, ls0, lstop = c.lp0, c.ls0, c.lstop
    base = L - 2.0 * c.lt0
    if bp > 0.0:
        T = (base - lp - ls0) / csp
        ls = ls0 + T / kss
        contact = has_stop and ls < lstop
        if contact:
            T = (base - lp - lstop) * kt2
            ls = lstop
        lpd = (T - kp * (lp - lp0)) / bp
        lsd = 0.0 if contact else (Ldot - lpd) / (csp * kss)
        return T, lpd, lp, lpd, ls, lsd
    # no pole damping: the chain is algebraic
    lpa = (base - ls0 + csp * kp * lp0) / (1.0 + csp * kp)
    T = kp * (lpa - lp0)
    ls = ls0 + T / kss
    if has_stop and ls < lstop:
        lpa = ((base - lstop) * kt2 + kp * lp0) / (kt2 + kp)
        T = kp * (lpa - lp0)
        return T, 0.0, lpa, Ldot * kt2 / (kt2 + kp), lstop, 0.0
    lpv = Ldot / (1.0 + csp * kp)
    return T, 0.0, lpa, lpv, ls, kp * lpv / kss


# --- the stretch reflex (§4.3.2.7 eq. 4.3, docs/spec.md §7) --------------------------------------------
@njit(cache=True, error_model="numpy", forceinline=True)
def ia_rate(ls, vsf, W, j):
    """Ia rate (Hz) of lane j from the spindle SE length ls (m) and its filtered velocity vsf
    (m/s): gv v^e + gl d + mean if d > 0 and v > 0, gl d if d > 0 and v < 0, else 0 (d in mm,
    v in mm/s)."""
    d_mm = (ls - W[at(ROW.rref, j)]) * 1000.0
    v_mms = vsf * 1000.0
    if d_mm > 0.0 and v_mms > 0.0:
        return W[at(ROW.rvg, j)] * v_mms ** W[at(ROW.rve, j)] + W[at(ROW.rlg, j)] * d_mm + W[at(ROW.rmr, j)]
    if d_mm > 0.0 and v_mms < 0.0:
        return W[at(ROW.rlg, j)] * d_mm
    return 0.0


# --- the end condition (docs/spec.md §1, §8) -------------------------------------------------------------
@njit(cache=True, error_model="numpy", forceinline=True)
def end_state(end_mode, rel, t, trel, dt):
    """(released, free) of the right end at sample time t: Body3 is free in END_FREE, and in
    END_HELD from release_time trel on (selects only: vectorisable)."""
    held = end_mode == END_HELD
    rel = 1.0 if held & (rel == 0.0) & (t >= trel - _SNAP * dt) else rel
    return rel, (1.0 if (end_mode == END_FREE) | (rel != 0.0) else 0.0)


# --- the excitation-driven activation (He, Levine & Loeb 1991; docs/extending.md) ---------------
@njit(cache=True, error_model="numpy", forceinline=True)
def activation_rate(u, a, c):
    """da/dt = (u - a) / tau(u), 1 / tau(u) = u / tau_act + (1 - u) / tau_deact: first-order
    activation dynamics in the form of He, Levine & Loeb (1991) (c.iact = 1 / tau_act, c.ideact =
    1 / tau_deact).  For a constant u it is linear in a: a(t) = u + (a0 - u) exp(-t / tau(u)), so
    from rest with u = 1, a(tau_act) = 1 - 1/e."""
    return (u - a) * (u * c.iact + (1.0 - u) * c.ideact)


@njit(cache=True, error_model="numpy", forceinline=True)
def excitation_at(t, times, levels, n, i):
    """(u(t), node) of a piecewise-linear excitation: nodes times[:n], levels[:n]; i, the node
    found for an earlier t (the search goes on from there).  The first level before the first
    time, the last after the last; the same arithmetic as
    :meth:`musclepipe.model.protocols.Excitation.at`."""
    while i + 1 < n and t >= times[i + 1]:
        i += 1
    if t < times[0]:
        return levels[0], i
    if i + 1 == n:
        return levels[n - 1], i
    return levels[i] + (t - times[i]) * (levels[i + 1] - levels[i]) / (times[i + 1] - times[i]), i
