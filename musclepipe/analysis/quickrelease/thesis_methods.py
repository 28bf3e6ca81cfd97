"""The thesis's quick-release methods (§5.9) on the total-length record (Body3's position).

* ``upper``: the upper points of the post-release oscillation, starting with the 50 mm point at
  the release, fitted on the first four points; slope at the first point;
* ``middle``: the middle points between successive extremes (release point, first minimum,
  first maximum, ...), starting with the first middle point, first four points; slope there;
* each with the fit forms of MATLAB's curve fitting tool the thesis names: ``exp1``
  a*exp(b*t), ``exp`` a*exp(b*t)+c, ``power`` a*t^b (t = simulation time in s, as on the
  scope), ``poly3`` (cubic) and ``exp2`` a*exp(b*t)+c*exp(d*t);
* ``derivative``: the maximum negative derivative of the total length (np.gradient).

What they are given: the total-length record (Body3's position) after the release, the load ef
and Fmax (the saturation point of the hold's force record) -- data only, no parameter of the
model.  Each gives one velocity per load; the thesis then plots F/Fmax against v/Vmax (Vmax = the
largest initial slope of the method) and compares with the implemented fv.  We score that against
each frequency's own table, fv(v/Vmax * V0(f))/fv(0), V0(f) = the velocity at which that table
reaches zero (:func:`table_vmax`: 44 cm/s at 100 Hz, 22 cm/s at 20 Hz, §4.3.2.2).  Scaling every
frequency by 44 cm/s instead reads the 20 Hz table (which ends at 22 cm/s) on its linear
extrapolation, where it is negative; ``fv_norm_at_v44`` keeps that reading for comparison.
"""

from __future__ import annotations

import math
import warnings
from typing import Sequence

import numpy as np
import pandas as pd
from scipy.optimize import OptimizeWarning, curve_fit
from scipy.signal import find_peaks

from musclepipe.analysis.quickrelease.runs import Release, release_index
from musclepipe.model.relations import THESIS_RELATIONS, VMAX_CM_S, Relations, fv

POINTS = 4  # the thesis fits the first four point pairs
FIT_FORMS: tuple[str, ...] = ("exp1", "exp", "power", "poly3", "exp2")


def extremes(t: np.ndarray, x: np.ndarray, k_rel: int) -> list[int]:
    """Indices of the alternating extremes after the release: release point (an upper point),
    first minimum, first maximum, ...  Peaks closer than 10 ms or less prominent than 0.2 % of
    the first swing are ripple, not oscillation."""
    xs = x[k_rel:]
    dt = t[1] - t[0]
    swing = max(float(np.ptp(xs[: int(round(0.05 / dt))])), 1e-9)
    kw = dict(distance=max(1, int(round(0.01 / dt))), prominence=2e-3 * swing)
    mx, _ = find_peaks(xs, **kw)
    mn, _ = find_peaks(-xs, **kw)
    ev = sorted([(int(i), 1) for i in mx] + [(int(i), -1) for i in mn])
    seq: list[tuple[int, int]] = [(0, 1)]
    for i, kind in ev:
        if i == 0:
            continue
        if kind == seq[-1][1]:  # two of a kind: keep the more extreme
            j = seq[-1][0]
            if (kind == 1 and xs[i] > xs[j] and len(seq) > 1) or (kind == -1 and xs[i] < xs[j]):
                seq[-1] = (i, kind)
            continue
        seq.append((i, kind))
    return [k_rel + i for i, _ in seq]


def upper_points(t: np.ndarray, x: np.ndarray, k_rel: int, n: int = POINTS) -> tuple[np.ndarray, np.ndarray]:
    idx = [i for j, i in enumerate(extremes(t, x, k_rel)) if j % 2 == 0][:n]
    return t[idx], x[idx]


def middle_points(t: np.ndarray, x: np.ndarray, k_rel: int, n: int = POINTS) -> tuple[np.ndarray, np.ndarray]:
    e = extremes(t, x, k_rel)
    tm = np.array([0.5 * (t[a] + t[b]) for a, b in zip(e[:-1], e[1:])])[:n]
    xm = np.array([0.5 * (x[a] + x[b]) for a, b in zip(e[:-1], e[1:])])[:n]
    return tm, xm


def _quiet_fit(fn, tt, xx, p0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OptimizeWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        p, _ = curve_fit(fn, tt, xx, p0=p0, maxfev=20000)
    return p


#: Exponential rates in the ``exp`` and ``exp2`` fits are bounded by RATE_BOUND / (span of the
#: four points): the fitted curve is an envelope over three oscillation half-periods or more.
#: Unbounded, ``exp2`` (four parameters through four points) degenerates: we measured slopes of
#: up to 3e5 cm/s from exponentials with sub-millisecond time constants.
RATE_BOUND = 10.0


def _linear_part(tau, xp, rates, two):
    """Least-squares amplitudes for fixed rates: exp (a e^{b t} + c) or exp2 (a e^{b t} + c e^{d t})."""
    cols = [np.exp(rates[0] * tau), np.exp(rates[1] * tau) if two else np.ones_like(tau)]
    A = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(A, xp, rcond=None)
    r = A @ coef - xp
    return coef, float(r @ r)


def _varpro_slope(tau, xp, rmax, two):
    """Slope at tau = 0 of the ``exp`` / ``exp2`` fit, rates in [-rmax, rmax]: the amplitudes are
    linear given the rates (variable projection), the rates from a grid, refined by Nelder-Mead."""
    from scipy.optimize import minimize

    grid = np.linspace(-rmax, rmax, 81)
    if two:
        cand = [(b, d) for i, b in enumerate(grid) for d in grid[i + 1:]]
    else:
        cand = [(b, 0.0) for b in grid if abs(b) > 1e-9 * rmax]
    ss = [_linear_part(tau, xp, c, two)[1] for c in cand]
    x0 = np.array(cand[int(np.argmin(ss))])
    n = 2 if two else 1

    def cost(z):
        z = np.clip(z, -rmax, rmax)
        return _linear_part(tau, xp, (z[0], z[1] if two else 0.0), two)[1]

    res = minimize(cost, x0[:n], method="Nelder-Mead", options=dict(xatol=1e-6 * rmax, fatol=1e-14, maxiter=400))
    z = np.clip(res.x, -rmax, rmax) if res.fun <= min(ss) else x0[:n]
    rates = (z[0], z[1] if two else 0.0)
    coef, _ = _linear_part(tau, xp, rates, two)
    return float(coef[0] * rates[0] + (coef[1] * rates[1] if two else 0.0))


def fit_slope(tp: np.ndarray, xp: np.ndarray, form: str) -> float:
    """Slope (mm/s) at the first point of the curve ``form`` fitted through (tp s, xp mm).

    Exponential forms are fitted in tau = t - tp[0] (the same family as in t, better
    conditioned); ``power`` in the scope's time t itself.  NaN when the fit fails.
    """
    if len(tp) < POINTS or not np.all(np.isfinite(xp)):
        return math.nan
    tau = tp - tp[0]
    span = max(float(tau[-1]), 1e-6)
    rmax = RATE_BOUND / span
    try:
        if form == "poly3":
            c = np.polyfit(tau, xp, 3)
            return float(c[-2])
        if form == "exp1":
            b0, la0 = np.polyfit(tau, np.log(xp), 1)
            a, b = _quiet_fit(lambda s, a, b: a * np.exp(b * s), tau, xp, (math.exp(la0), b0))
            return float(a * b)
        if form == "power":
            b0, la0 = np.polyfit(np.log(tp), np.log(xp), 1)
            a, b = _quiet_fit(lambda s, a, b: a * s ** b, tp, xp, (math.exp(la0), b0))
            return float(a * b * tp[0] ** (b - 1.0))
        if form == "exp":
            return _varpro_slope(tau, xp, rmax, two=False)
        if form == "exp2":
            return _varpro_slope(tau, xp, rmax, two=True)
    except (RuntimeError, ValueError, np.linalg.LinAlgError):
        return math.nan
    raise ValueError(f"unknown fit form {form!r}")


def derivative_velocity(frame: pd.DataFrame) -> float:
    """The thesis's derivative method: -min d(total length)/dt after the release, cm/s."""
    t = frame["time_s"].to_numpy()
    x = frame["total_length_mm"].to_numpy()
    k = release_index(frame)
    g = np.gradient(x, t)[k:]
    return float(-np.min(g)) / 10.0  # mm/s -> cm/s


def thesis_method_velocities(run: Release) -> dict[str, float]:
    """Shortening velocity (cm/s, positive = shortening) of every thesis method for one run."""
    t = run.frame["time_s"].to_numpy()
    x = run.frame["total_length_mm"].to_numpy()
    k = release_index(run.frame)
    out = {}
    for name, pts in (("upper", upper_points), ("middle", middle_points)):
        tp, xp = pts(t, x, k)
        for form in FIT_FORMS:
            out[f"{name}-{form}"] = -fit_slope(tp, xp, form) / 10.0
    out["derivative"] = derivative_velocity(run.frame)
    return out


def table_vmax(frequency: int, relations: Relations = THESIS_RELATIONS) -> float:
    """V0(f), cm/s: the smallest shortening velocity at which the fv table of ``frequency`` reaches
    zero (linear between its nodes); the last node when it never does, so that scoring reads the
    table and never its extrapolation.  The thesis's tables: 44, 38.5, 33, 27.5, 22 cm/s at 100,
    80, 60, 40, 20 Hz (§4.3.2.2 ii gives Vmax = 44 cm/s for the 100 Hz table)."""
    v, y = (np.asarray(a, float) for a in relations.fv[frequency])
    for i in range(1, len(v)):
        if v[i] > 0.0 and y[i] <= 0.0:
            return float(v[i - 1] + (v[i] - v[i - 1]) * y[i - 1] / (y[i - 1] - y[i])) if y[i - 1] > 0.0 else float(v[i])
    return float(v[-1])


THESIS_METHODS: tuple[str, ...] = tuple(f"{n}-{f}" for n in ("upper", "middle") for f in FIT_FORMS) + ("derivative",)


def thesis_points(runs: Sequence[Release]) -> pd.DataFrame:
    """One row per (run, thesis method): load, Fmax, velocity, its normalisation and the
    implemented fv at the normalised velocity (``runs``: e.g. :func:`thesis_runs`):
    ``fv_norm_at_v`` on the frequency's own table (v_norm * :func:`table_vmax`), ``fv_norm_at_v44``
    at v_norm * 44 cm/s at every frequency (the earlier reading; ``beyond_table_44`` marks the
    points it took off the table's end), ``fv_norm_at_v_absolute`` at v itself (cm/s)."""
    rows = []
    for r in runs:
        for m, v in thesis_method_velocities(r).items():
            rows.append(dict(method=m, frequency_hz=r.frequency, load_N=r.load, fmax_N=r.fmax, v_cm_s=v))
    df = pd.DataFrame(rows)
    vmax = df.groupby(["method", "frequency_hz"])["v_cm_s"].transform("max")
    df["f_norm"] = df["load_N"] / df["fmax_N"]
    df["v_norm"] = df["v_cm_s"] / vmax
    v0 = df["frequency_hz"].map(lambda f: table_vmax(int(f)))
    df["vmax_table_cm_s"] = v0
    df["fv_norm_at_v"] = [float(fv(f, vn * w) / fv(f, 0.0)) for f, vn, w in zip(df.frequency_hz, df.v_norm, v0)]
    df["fv_norm_at_v44"] = [float(fv(f, vn * VMAX_CM_S) / fv(f, 0.0)) for f, vn in zip(df.frequency_hz, df.v_norm)]
    df["beyond_table_44"] = df["v_norm"] * VMAX_CM_S > v0 + 1e-12
    df["fv_norm_at_v_absolute"] = [float(fv(f, v) / fv(f, 0.0)) for f, v in zip(df.frequency_hz, df.v_cm_s)]
    return df
