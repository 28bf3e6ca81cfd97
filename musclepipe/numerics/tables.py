"""The fv and fl tables of :class:`musclepipe.model.relations.Relations` as the kernel's arrays.

fl (zero outside its first and last node, Fig. 4.29) is a list of pieces: on piece i,
fl(r) = lo_i + (min((r - a_i) k_i, cap_i) - o_i) d_i, the piece picked as the last one whose
start <= r.  For equally spaced nodes every piece has a = x_0, k = (n - 1) / (x_last - x_0),
o_i = i and cap = n - 1 - 1e-9, which is the thesis's lookup s = (r - 0.6) * 10, clamped to
7.999999999, in the same floating-point operations (the thesis tables give the same bits as
the hand-written lookup they replace); a piece then starts at the smallest double r with
(r - a) k >= i, so that choosing it by the start ratios is floor(s).  Other spacings have
a_i = x_i, k_i = 1 / (x_i+1 - x_i), o = 0 and no cap.

fv (Simulink's Interp-Extrap, §4.3.2.2) keeps its nodes; node pair i applies from ``start_i``
(x_i, but -inf for the first pair and +inf past the last), so the end pairs extrapolate.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple, Sequence

import numpy as np

from musclepipe.model.relations import Relations
from musclepipe.numerics.layout import FL_FIELDS, FV_FIELDS


class Tables(NamedTuple):
    """Per run r: fl pieces ``fl[r, field, piece]`` (the column after the last piece holds, as
    its start, where the last piece ends), their count, [first node, last node] of fl, and fv
    nodes ``fv[r, field, node]`` with their count."""

    fl: np.ndarray
    fl_n: np.ndarray
    fl_bounds: np.ndarray
    fv: np.ndarray
    fv_n: np.ndarray


def _first_at_least(a: float, k: float, target: float) -> float:
    """The smallest double r with (r - a) * k >= target (k > 0), in float64 like the kernel."""
    r = a + target / k
    while (r - a) * k < target:
        r = math.nextafter(r, math.inf)
    while (math.nextafter(r, -math.inf) - a) * k >= target:
        r = math.nextafter(r, -math.inf)
    return r


@functools.lru_cache(maxsize=256)
def _fl_pieces(x: tuple, y: tuple) -> np.ndarray:
    t = fl_pieces(x, y)
    t.flags.writeable = False
    return t


@functools.lru_cache(maxsize=256)
def _fv_nodes(x: tuple, y: tuple) -> np.ndarray:
    t = fv_nodes(x, y)
    t.flags.writeable = False
    return t


def fl_pieces(x: Sequence[float], y: Sequence[float]) -> np.ndarray:
    """The (len(FL_FIELDS), n_pieces + 1) array of one fl table (module docstring)."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    n = len(x) - 1
    t = np.zeros((len(FL_FIELDS), n + 1))
    t[FL_FIELDS.lo, :n] = y[:-1]
    t[FL_FIELDS.d, :n] = y[1:] - y[:-1]
    span = x[-1] - x[0]
    uniform = np.all(np.abs(x - (x[0] + np.arange(n + 1) * (span / n))) <= 1e-12 * np.max(np.abs(x)))
    if uniform:
        k = n / span
        cap = n - 1e-9
        t[FL_FIELDS.a, :n] = x[0]
        t[FL_FIELDS.k, :n] = k
        t[FL_FIELDS.o, :n] = np.arange(n)
        t[FL_FIELDS.cap, :n] = cap
        t[FL_FIELDS.start, 0] = x[0]
        for i in range(1, n):
            t[FL_FIELDS.start, i] = _first_at_least(x[0], k, float(i))
        t[FL_FIELDS.start, n] = _first_at_least(x[0], k, cap)  # the clamped end: full lookup there
    else:
        t[FL_FIELDS.a, :n] = x[:-1]
        t[FL_FIELDS.k, :n] = 1.0 / (x[1:] - x[:-1])
        t[FL_FIELDS.cap, :n] = np.inf
        t[FL_FIELDS.start, :n] = x[:-1]
        t[FL_FIELDS.start, n] = math.nextafter(x[-1], math.inf)
    return t


def fv_nodes(x: Sequence[float], y: Sequence[float]) -> np.ndarray:
    """The (len(FV_FIELDS), n) array of one fv table."""
    t = np.zeros((len(FV_FIELDS), len(x)))
    t[FV_FIELDS.x] = x
    t[FV_FIELDS.y] = y
    t[FV_FIELDS.start] = x
    t[FV_FIELDS.start, 0] = -np.inf
    t[FV_FIELDS.start, -1] = np.inf
    return t


def kernel_tables(relations: Relations | Sequence[Relations], frequencies: Sequence[int]) -> Tables:
    """The runs' tables (one per run, by its frequency, from ``relations`` or from each run's own
    entry of a sequence of them), padded to the longest.  Each table's arrays are computed once
    per process (a Relations holds its tables as tuples of floats): the pieces' start ratios cost
    more than simulating a short run."""
    rels = [relations] * len(frequencies) if isinstance(relations, Relations) else list(relations)
    fl = [_fl_pieces(*r.fl[f]) for r, f in zip(rels, frequencies)]
    fv = [_fv_nodes(*r.fv[f]) for r, f in zip(rels, frequencies)]
    R = len(frequencies)
    fla = np.zeros((R, len(FL_FIELDS), max(a.shape[1] for a in fl)))
    fva = np.zeros((R, len(FV_FIELDS), max(a.shape[1] for a in fv)))
    for r in range(R):
        fla[r, :, :fl[r].shape[1]] = fl[r]
        fva[r, :, :fv[r].shape[1]] = fv[r]
    bounds = np.array([(r.fl[f][0][0], r.fl[f][0][-1]) for r, f in zip(rels, frequencies)], dtype=np.float64)
    return Tables(fla, np.array([a.shape[1] - 1 for a in fl], dtype=np.int64), bounds.reshape(R, 2), fva,
                  np.array([a.shape[1] for a in fv], dtype=np.int64))
