"""Quick-release analysis of Model 9 (§2.3, §4.3.9, §5.9; SPEC §8).

Two parts.

**The thesis's methods** on the total-length record (Body3's position) after the release:

* ``upper``: the upper points of the post-release oscillation, starting with the 50 mm point at
  the release, fitted on the first four points; slope at the first point;
* ``middle``: the middle points between successive extremes (release point, first minimum,
  first maximum, ...), starting with the first middle point, first four points; slope there;
* each with the fit forms of MATLAB's curve fitting tool the thesis names: ``exp1``
  a*exp(b*t), ``exp`` a*exp(b*t)+c, ``power`` a*t^b (t = simulation time in s, as on the
  scope), ``poly3`` (cubic) and ``exp2`` a*exp(b*t)+c*exp(d*t);
* ``derivative``: the maximum negative derivative of the total length (np.gradient).

Each gives one velocity per load; the thesis then plots F/Fmax (Fmax = saturation point of the
hold) against v/Vmax (Vmax = the largest initial slope of the method) and compares with the
implemented fv, normalised as fv(v)/fv(0) against v/44 cm/s (SPEC §3).  We measure that
comparison as the rms of F/Fmax - fv(f, 44 v/Vmax)/fv(f, 0) over the loads.

**Ours** (:func:`reconstruct`): invert the documented model.  Signals used: the total length,
the force record (the catch force during the hold -- the thesis's Fig 5.50 scope, from which it
reads Fmax -- and the load ef after the release) and the documented parameters, tables, twitch
and stimulus train.  Body3's equation gives the tendon force (tr = ef - m3 x3''); the tendon
stiffness gives Body2's position x2; the CE, PE and damper forces cancel in the momentum of
Body1 + Body2, so m (x1 + x2)'' = k (x3 - (x1 + x2)) gives x1 + x2 by filtering the total length
through Body1's oscillator (no derivative); hence the CE length and velocity.  Body2's equation
gives the muscle tension, from which the PE and damper forces are subtracted to leave the CE
force; dividing by the twitch drive gain*h(tau)*fl(L/Lo) leaves fv.  The velocity fv sees is the
documented 500-tap moving average of the reconstructed CE velocity, so the pairs (filtered
velocity, fv) are compared with the implemented table directly.  The hold phase (the filter's
history) follows from the catch force and the left/right symmetry of the held muscle.

Protocols: ``thesis`` (loads 0.05..0.95 Fmax, release at 1 s from the 50 mm hold) and ``wide``
(:func:`wide_protocol`): the muscle held at the length that puts the CE at Lo during the hold, and
loads Fiso - b*u for nominal damper velocities u = +-0.05..0.5 m/s (assisting loads below zero
for fast shortening, loads above Fiso for lengthening), because with the thesis's loads the
parallel damper caps the filtered CE velocity at a few cm/s.

Everything here comes from :func:`musclepipe.simulate` runs; :func:`write_report` writes
``quick_release.csv`` and ``quick_release_notes.md``.  ``python -m musclepipe.analysis.quickrelease
[DIR]`` does the same (default DIR: ``reports``).
"""

from __future__ import annotations

import functools
import math
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.optimize import OptimizeWarning, brentq, curve_fit
from scipy.signal import find_peaks, lfilter, savgol_filter

from musclepipe.model.parameters import resolve
from musclepipe.model.relations import FL_FACTOR, VMAX_CM_S, fl, fv
from musclepipe.numerics.quantities import ending_point, saturation_point
from musclepipe.numerics.solve import simulate

MODEL = 9
THESIS_FREQUENCIES_HZ: tuple[int, ...] = (100, 80, 60, 40, 20)
#: Thesis protocol: loads as fractions of the saturation point (from small to just below it).
LOAD_FRACTIONS: tuple[float, ...] = (0.05, 0.2, 0.35, 0.5, 0.65, 0.8, 0.95)
#: Wide protocol: nominal damper velocities u (m/s); load = Fiso - pe_damping * u.
WIDE_U_M_S: tuple[float, ...] = (-0.5, -0.4, -0.3, -0.2, -0.1, -0.05, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
DURATION_S = 2.0
POINTS = 4  # the thesis fits the first four point pairs
FIT_FORMS: tuple[str, ...] = ("exp1", "exp", "power", "poly3", "exp2")

# --- our reconstruction's numerical settings ---
SG_WINDOW = 9  # Savitzky-Golay window (samples) for the derivatives of sampled signals
SG_ORDER = 6
STIM_GUARD_S = 5e-4  # samples this close to a stimulus are not used (the CE force jumps there)
DRIVE_FLOOR = 0.05  # samples whose drive gain*h*fl is below this fraction of gain*h(0)*max fl are not used
N_BINS = 20  # velocity bins over the explored range for the binned (relation) error
MIN_PER_BIN = 20
TARGET_RMS = 0.05


# ----------------------------------------------------------------------------------------------
# runs


@dataclass(frozen=True)
class Release:
    """One quick-release run."""

    protocol: str  # "thesis" or "wide"
    frequency: int
    load: float  # ef (N)
    fmax: float  # saturation point of the hold (N)
    overrides: tuple[tuple[str, float], ...]
    frame: pd.DataFrame


@functools.lru_cache(maxsize=None)
def _run(frequency: int, load: float, overrides: tuple = (), duration: float = DURATION_S) -> pd.DataFrame:
    return simulate(MODEL, frequency, load, duration, dict(overrides))


def fmax(frequency: int, overrides: tuple = ()) -> float:
    """Saturation point of the hold (Table 5.5), from a Model 9 run (the hold is load-independent)."""
    return saturation_point(_run(frequency, 0.0, overrides))


@functools.lru_cache(maxsize=None)
def thesis_runs(frequencies: tuple[int, ...] = THESIS_FREQUENCIES_HZ,
                fractions: tuple[float, ...] = LOAD_FRACTIONS) -> tuple[Release, ...]:
    """The thesis protocol: at every frequency, loads fraction * Fmax, Fmax computed."""
    out = []
    for f in frequencies:
        fm = fmax(f)
        for q in fractions:
            ef = round(q * fm, 6)
            out.append(Release("thesis", f, ef, fm, (), _run(f, ef)))
    return tuple(out)


@functools.lru_cache(maxsize=None)
def optimal_hold_length(frequency: int) -> float:
    """ce_initial_length (m) at which the CE sits at Lo during the hold (ending point = Lo).

    The classic experimental choice (hold the muscle at the length of maximal isometric force);
    found by Brent's method on the ending point of hold-only Model 9 runs, to 1 um.
    """
    lo = resolve()["ce_optimal_length"]

    def gap(ce0: float) -> float:
        df = simulate(MODEL, frequency, 0.0, 1.0, {"ce_initial_length": ce0})
        return ending_point(df) * 1e-3 - lo

    return brentq(gap, lo, lo + 0.04, xtol=1e-6)


@functools.lru_cache(maxsize=None)
def wide_protocol(frequencies: tuple[int, ...] = THESIS_FREQUENCIES_HZ,
                  u_m_s: tuple[float, ...] = WIDE_U_M_S) -> tuple[Release, ...]:
    """Our protocol: CE at Lo during the hold, loads Fiso - b*u over +-u (see the module doc)."""
    b = resolve()["pe_damping"]
    out = []
    for f in frequencies:
        ov = (("ce_initial_length", round(optimal_hold_length(f), 9)),)
        fiso = fmax(f, ov)
        for u in u_m_s:
            ef = round(fiso - b * u, 6)
            out.append(Release("wide", f, ef, fiso, ov, _run(f, ef, ov)))
    return tuple(out)


def release_index(frame: pd.DataFrame) -> int:
    p = frame.attrs["musclepipe"]["parameters"]
    return int(round(p["release_time"] / p["filter_period"]))


# ----------------------------------------------------------------------------------------------
# the thesis's methods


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


THESIS_METHODS: tuple[str, ...] = tuple(f"{n}-{f}" for n in ("upper", "middle") for f in FIT_FORMS) + ("derivative",)


def thesis_points(runs: Sequence[Release] | None = None) -> pd.DataFrame:
    """One row per (run, thesis method): load, Fmax, velocity, its normalisation and the
    implemented fv at the normalised velocity."""
    runs = thesis_runs() if runs is None else runs
    rows = []
    for r in runs:
        for m, v in thesis_method_velocities(r).items():
            rows.append(dict(method=m, frequency_hz=r.frequency, load_N=r.load, fmax_N=r.fmax, v_cm_s=v))
    df = pd.DataFrame(rows)
    vmax = df.groupby(["method", "frequency_hz"])["v_cm_s"].transform("max")
    df["f_norm"] = df["load_N"] / df["fmax_N"]
    df["v_norm"] = df["v_cm_s"] / vmax
    df["fv_norm_at_v"] = [float(fv(f, vn * VMAX_CM_S) / fv(f, 0.0)) for f, vn in zip(df.frequency_hz, df.v_norm)]
    df["fv_norm_at_v_absolute"] = [float(fv(f, v) / fv(f, 0.0)) for f, v in zip(df.frequency_hz, df.v_cm_s)]
    return df


# ----------------------------------------------------------------------------------------------
# ours: invert the documented model


def observed_signals(frame: pd.DataFrame, load: float) -> pd.DataFrame:
    """What an experimenter records: time, total length, and the force record -- the catch force
    (the tendon force, Fig 5.50) during the hold and the load ef after the release."""
    k = release_index(frame)
    force = frame["se_force_N"].to_numpy().copy()
    force[k:] = load
    return pd.DataFrame({"time_s": frame["time_s"].to_numpy(), "total_length_mm": frame["total_length_mm"].to_numpy(),
                         "force_N": force})


def twitch_g(p: Mapping[str, float], tau: np.ndarray) -> np.ndarray:
    """h(tau) in grams (eq. 4.1, SPEC §2)."""
    return p["twitch_a1"] * np.exp(-tau / p["twitch_tau1"]) - p["twitch_a2"] * np.exp(-tau / p["twitch_tau2"])


def _d(x: np.ndarray, deriv: int, dt: float) -> np.ndarray:
    return savgol_filter(x, SG_WINDOW, SG_ORDER, deriv=deriv, delta=dt, mode="interp")


def body1_response(u: np.ndarray, y0: float, yd0: float, k: float, m: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact response (y, y') at the samples of m y'' = u(t) - k y, y(0) = y0, y'(0) = yd0, for u
    linear between samples h apart (first-order hold), as a 2nd-order IIR filter.

    Recursion x[j+1] = P x[j] + (G0 - G1) u[j] + G1 u[j+1] (P = exp(A h)); in xi = x - G1 u it is
    xi[j+1] = P xi[j] + g u[j], g = P G1 + G0 - G1: the forced part by lfilter, the free part
    from xi[0] in closed form.
    """
    w = math.sqrt(k / m)
    c, s = math.cos(w * h), math.sin(w * h)
    P = np.array([[c, s / w], [-w * s, c]])
    G0 = np.array([(1.0 - c) / w ** 2, s / w]) / m
    G1 = np.array([(w * h - s) / w ** 3, (1.0 - c) / w ** 2]) / (m * h)
    g = P @ G1 + G0 - G1
    M = np.array([[-P[1, 1], P[0, 1]], [P[1, 0], -P[0, 0]]])
    a = np.array([1.0, -np.trace(P), np.linalg.det(P)])
    xi0 = np.array([y0, yd0]) - G1 * u[0]
    tau = np.arange(len(u)) * h
    cw, sw = np.cos(w * tau), np.sin(w * tau)
    free = (cw * xi0[0] + sw / w * xi0[1], -w * sw * xi0[0] + cw * xi0[1])
    out = []
    for row in range(2):
        b = np.array([0.0, g[row], (M @ g)[row]])
        out.append(free[row] + lfilter(b, a, u) + G1[row] * u)
    return out[0], out[1]


#: Ablations of :func:`reconstruct`: each drops one piece of the model knowledge.
ABLATIONS: Mapping[str, dict] = {
    "no-filter": dict(use_filter=False),  # fv read at the instantaneous CE velocity
    "no-damper": dict(remove_damper=False),  # the parallel damper's force left in the CE force
    "no-pe": dict(remove_pe=False),  # the PE's force left in the CE force
    "no-fl": dict(divide_fl=False),  # fl taken as its peak (CE assumed at Lo)
}


def reconstruct(observed: pd.DataFrame, frequency: int, load: float,
                parameters: Mapping[str, float] | None = None, release_time: float | None = None, *,
                use_filter: bool = True, remove_damper: bool = True, remove_pe: bool = True,
                divide_fl: bool = True) -> pd.DataFrame:
    """CE length, velocity, filtered velocity, force and fv from the observed signals alone.

    observed: :func:`observed_signals` (time_s, total_length_mm, force_N); parameters: the
    documented values (default the thesis's, with ``release_time``).  Returns one row per sample
    from the release on, with ``used`` marking the samples that enter the fv estimate (not within
    STIM_GUARD_S of a stimulus, drive above DRIVE_FLOOR of its isometric peak).  The keyword
    flags switch off one piece of the inversion each (:data:`ABLATIONS`); with ``use_filter``
    off, ``ce_velocity_filtered_cm_s`` is the unfiltered velocity.
    """
    p = dict(resolve() if parameters is None else parameters)
    if release_time is not None:
        p["release_time"] = release_time
    dt = p["filter_period"]
    t = observed["time_s"].to_numpy()
    x3 = observed["total_length_mm"].to_numpy() * 1e-3
    force = observed["force_N"].to_numpy()
    kse, se0, m3, m = p["se_stiffness"], p["se_rest_length"], p["load_mass"], 0.5 * p["muscle_mass"]
    kr = int(round(p["release_time"] / dt))
    n = len(t)
    # tendon (right SE) tension: the catch force while held, Body3's equation after the release
    tr = np.empty(n)
    tr[:kr] = force[:kr]
    a3 = _d(x3[kr:], 2, dt)
    tr[kr:] = load - m3 * a3
    # at the release sample itself the one-sided x3'' is least accurate; the tendon force is
    # smooth there, so continue the catch force (cubic extrapolation of the last four samples)
    tr[kr] = 4.0 * force[kr - 1] - 6.0 * force[kr - 2] + 4.0 * force[kr - 3] - force[kr - 4]
    x2 = x3 - se0 - tr / kse
    # Q = x1 + x2: the CE, PE and damper forces cancel in Body1 + Body2, so m Q'' = k (x3 - Q):
    # Q is the total length passed through Body1's oscillator, no derivative needed.  While
    # held, the muscle is symmetric (left tendon = right tendon): Q = x3, Q' = 0.
    Q = x3.copy()
    Qd = np.zeros(n)
    # (node values corrected by -h^2/12 x3'' so that the linear hold has the interval means of
    # the curved x3: the hold's error drops from O(h^2) to O(h^4))
    Q[kr:], Qd[kr:] = body1_response(kse * (x3[kr:] - dt * dt / 12.0 * a3), x3[kr], 0.0, kse, m, dt)
    # Body2 (derivatives one-sided on each side of the release; the release is a stimulus instant,
    # after which the CE force jumps, so the velocity at the release sample is the held side's)
    v2 = np.concatenate([_d(x2[:kr + 1], 1, dt), _d(x2[kr + 1:], 1, dt)])
    a2 = np.concatenate([_d(x2[:kr], 2, dt), _d(x2[kr:], 2, dt)])
    L = 2.0 * x2 - Q  # x2 - x1
    v = Qd - 2.0 * v2  # x1' - x2', shortening positive
    tm = (tr - m * a2)[kr:]  # muscle tension from Body2's equation
    taps = int(p["filter_taps"])
    vf = np.convolve(v, np.full(taps, 1.0 / taps))[:n] if use_filter else v  # ZOH + moving average, zero history
    fce = tm.copy()
    if remove_pe:
        fce -= p["pe_stiffness"] * (L[kr:] - p["pe_rest_length"])
    if remove_damper:
        fce += p["pe_damping"] * v[kr:]
    tp = t[kr:]
    n_stim = np.floor(tp * frequency + 1e-9)
    since = tp - n_stim / frequency
    flv = fl(frequency, L[kr:] / p["ce_optimal_length"]) if divide_fl else np.full(len(tp), max(FL_FACTOR[frequency]))
    drive = p["newtons_per_gram"] * twitch_g(p, since) * flv
    peak = p["newtons_per_gram"] * twitch_g(p, np.array(0.0)) * max(FL_FACTOR[frequency])
    guard = (since < STIM_GUARD_S) | (1.0 / frequency - since < STIM_GUARD_S)
    used = (~guard) & (drive > DRIVE_FLOOR * peak)
    with np.errstate(divide="ignore", invalid="ignore"):
        fv_est = np.where(drive != 0.0, fce / drive, np.nan)
    return pd.DataFrame({
        "time_s": tp, "se_force_N": tr[kr:], "ce_length_mm": L[kr:] * 1e3, "ce_velocity_cm_s": v[kr:] * 1e2,
        "ce_velocity_filtered_cm_s": vf[kr:] * 1e2, "ce_force_N": fce, "drive_N": drive, "fv_estimate": fv_est,
        "used": used,
    })


def reconstruct_run(run: Release, **flags) -> pd.DataFrame:
    p = run.frame.attrs["musclepipe"]["parameters"]
    return reconstruct(observed_signals(run.frame, run.load), run.frequency, run.load, p, **flags)


def ours_samples(runs: Sequence[Release], **flags) -> pd.DataFrame:
    """Used samples of all runs: filtered velocity, fv estimate, implemented fv there."""
    parts = []
    for r in runs:
        rec = reconstruct_run(r)
        if flags:  # an ablation: same samples as the full inversion
            used = rec["used"].to_numpy()
            rec = reconstruct_run(r, **flags)
            rec = rec[used]
        else:
            rec = rec[rec["used"]]
        parts.append(pd.DataFrame({
            "frequency_hz": r.frequency, "load_N": r.load, "time_s": rec["time_s"].to_numpy(),
            "vf_cm_s": rec["ce_velocity_filtered_cm_s"].to_numpy(), "fv_estimate": rec["fv_estimate"].to_numpy(),
            "fv_true": fv(r.frequency, rec["ce_velocity_filtered_cm_s"].to_numpy()),
        }))
    return pd.concat(parts, ignore_index=True)


def binned_relation(samples: pd.DataFrame, frequency: int) -> pd.DataFrame:
    """The recovered relation: mean fv estimate in N_BINS equal velocity bins over the explored
    range (bins with at least MIN_PER_BIN samples), beside the implemented fv there."""
    s = samples[samples.frequency_hz == frequency]
    v = s["vf_cm_s"].to_numpy()
    edges = np.linspace(v.min(), v.max(), N_BINS + 1)
    which = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, N_BINS - 1)
    rows = []
    for b in range(N_BINS):
        sel = which == b
        if sel.sum() < MIN_PER_BIN:
            continue
        rows.append(dict(frequency_hz=frequency, v_center_cm_s=0.5 * (edges[b] + edges[b + 1]), n=int(sel.sum()),
                         v_mean_cm_s=float(v[sel].mean()), fv_estimate=float(s["fv_estimate"].to_numpy()[sel].mean()),
                         fv_true=float(s["fv_true"].to_numpy()[sel].mean())))
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------------------------
# the table


def _rms(x) -> float:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if len(x) else math.nan


def _thesis_rows(points: pd.DataFrame) -> list[dict]:
    rows = []
    for (m, f), g in points.groupby(["method", "frequency_hz"], sort=False):
        ok = g[np.isfinite(g.v_cm_s)]
        rows.append(dict(
            method=m, protocol="thesis", frequency_hz=int(f), n_points=int(len(ok)),
            v_min_cm_s=float(ok.v_cm_s.min()) if len(ok) else math.nan,
            v_max_cm_s=float(ok.v_cm_s.max()) if len(ok) else math.nan,
            fv_rms_error=_rms(ok.f_norm - ok.fv_norm_at_v),
            fv_rms_error_absolute_v=_rms(ok.f_norm - ok.fv_norm_at_v_absolute),
            fv_rms_error_binned=math.nan, vmax_cm_s=float(ok.v_cm_s.max()) if len(ok) else math.nan,
            fmax_N=float(g.fmax_N.iloc[0]),
        ))
    return rows


def _ours_rows(name: str, protocol: str, runs: Sequence[Release], **flags) -> list[dict]:
    s = ours_samples(runs, **flags)
    rows = []
    for f in dict.fromkeys(r.frequency for r in runs):
        sf = s[s.frequency_hz == f]
        fv0 = float(fv(f, 0.0))
        rel = binned_relation(s, f)
        rows.append(dict(
            method=name, protocol=protocol, frequency_hz=int(f), n_points=int(len(sf)),
            v_min_cm_s=float(sf.vf_cm_s.min()), v_max_cm_s=float(sf.vf_cm_s.max()),
            fv_rms_error=_rms((sf.fv_estimate - sf.fv_true) / fv0),
            fv_rms_error_absolute_v=_rms((sf.fv_estimate - sf.fv_true) / fv0),
            fv_rms_error_binned=_rms((rel.fv_estimate - rel.fv_true) / fv0),
            vmax_cm_s=math.nan, fmax_N=float(next(r.fmax for r in runs if r.frequency == f)),
        ))
    return rows


COLUMNS = ("method", "protocol", "frequency_hz", "n_points", "v_range_cm_s", "v_min_cm_s", "v_max_cm_s",
           "fv_rms_error", "fv_rms_error_binned", "fv_rms_error_absolute_v", "vmax_cm_s", "fmax_N")


@functools.lru_cache(maxsize=1)
def _table() -> pd.DataFrame:
    rows = _thesis_rows(thesis_points())
    rows += _ours_rows("ours-thesis-protocol", "thesis", thesis_runs())
    rows += _ours_rows("ours-wide-protocol", "wide", wide_protocol())
    for protocol, runs in (("thesis", thesis_runs()), ("wide", wide_protocol())):
        for name, flags in ABLATIONS.items():
            rows += _ours_rows(f"ablation-{name}-{protocol}-protocol", protocol, runs, **flags)
    df = pd.DataFrame(rows)
    df["v_range_cm_s"] = df["v_max_cm_s"] - df["v_min_cm_s"]
    return df[list(COLUMNS)]


def quick_release_table() -> pd.DataFrame:
    """One row per method and frequency.

    fv_rms_error: rms error in fv as a fraction of fv(0): for the thesis's methods over the loads,
    F/Fmax against fv(44 v/Vmax)/fv(0) (the thesis's comparison); for ours over every used
    sample, fv estimate against the implemented fv at the reconstructed filtered velocity.
    fv_rms_error_binned (ours): the same over velocity bins (uniform weight over the range).
    fv_rms_error_absolute_v (thesis methods): the velocity taken in cm/s, not rescaled to Vmax.
    v_min/max_cm_s, v_range_cm_s: the velocities the method measured (ours: the filtered CE
    velocity over the used samples -- the range the protocol explores).
    """
    return _table().copy()


# ----------------------------------------------------------------------------------------------
# diagnosis: why the thesis's methods fail


def diagnosis() -> pd.DataFrame:
    """Per frequency, from the thesis protocol's runs at the smallest load (true model signals):

    CE length at release, L/Lo, fl there relative to its peak; PE force at release and its share
    of the tendon force; the CE's shortening in the first 50 ms and fl at its end; at the first
    middle point (where the thesis's best method reads its slope): CE velocity, filtered
    velocity, fv actually applied and fv at the unfiltered velocity, and the damper's and PE's
    share of the CE force; the share of the first swing of total length that is tendon recoil;
    the derivative method's velocity; the post-release oscillation period.
    """
    rows = []
    runs = thesis_runs()
    for f in THESIS_FREQUENCIES_HZ:
        r = min((x for x in runs if x.frequency == f), key=lambda x: x.load)
        df = r.frame
        p = df.attrs["musclepipe"]["parameters"]
        k = release_index(df)
        t = df.time_s.to_numpy()
        x = df.total_length_mm.to_numpy()
        L = df.ce_length_mm.to_numpy()
        v = df.ce_velocity_cm_s.to_numpy()
        vf = df.ce_velocity_filtered_cm_s.to_numpy()
        fce = df.ce_force_N.to_numpy()
        Lr = L[k - 1]
        pe_r = p["pe_stiffness"] * (Lr - p["pe_rest_length"] * 1e3) * 1e-3
        fse_r = float(df.se_force_N.iloc[k - 1])
        e = extremes(t, x, k)
        tmid, _ = middle_points(t, x, k)
        km = int(round(tmid[0] / p["filter_period"]))
        pe_m = p["pe_stiffness"] * (L[km] - p["pe_rest_length"] * 1e3) * 1e-3
        damp_m = p["pe_damping"] * v[km] * 1e-2  # force the damper takes from the CE while shortening
        k50 = k + int(round(0.05 / p["filter_period"]))
        w50 = slice(k, k50)
        damper_50 = float(np.mean(p["pe_damping"] * v[w50] * 1e-2) / np.mean(fce[w50]))
        pe_50 = float(np.mean(p["pe_stiffness"] * (L[w50] - p["pe_rest_length"] * 1e3) * 1e-3) / np.mean(fce[w50]))
        swing = x[k] - x[e[1]]
        ce_short = L[k] - L[e[1]]
        period = float(np.mean(np.diff(t[[i for j, i in enumerate(e) if j % 2 == 0][:4]])))
        rows.append(dict(
            frequency_hz=f, load_N=r.load, fmax_N=r.fmax, ce_length_release_mm=Lr, ce_ratio_release=Lr / 40.0,
            fl_release_rel_peak=float(fl(f, Lr / 40.0) / max(FL_FACTOR[f])), pe_force_release_N=pe_r,
            pe_share_of_tendon_force=pe_r / fse_r, ce_force_needed_release_N=fse_r - pe_r,
            ce_shortening_50ms_mm=Lr - L[k50], fl_rel_peak_50ms=float(fl(f, L[k50] / 40.0) / max(FL_FACTOR[f])),
            t_first_middle_ms=(tmid[0] - t[k]) * 1e3, v_first_middle_cm_s=v[km], vf_first_middle_cm_s=vf[km],
            fv_applied_first_middle=float(df.fv_factor.iloc[km] / fv(f, 0.0)),
            fv_at_unfiltered_v=float(fv(f, v[km]) / fv(f, 0.0)),
            damper_share_of_ce_force_first_middle=damp_m / fce[km], pe_share_of_ce_force_first_middle=pe_m / fce[km],
            damper_share_of_ce_force_50ms=damper_50, pe_share_of_ce_force_50ms=pe_50,
            first_swing_mm=swing, tendon_share_of_first_swing=1.0 - ce_short / swing,
            derivative_velocity_cm_s=derivative_velocity(df), oscillation_period_ms=period * 1e3,
            filter_delay_ms=0.5 * (p["filter_taps"] - 1) * p["filter_period"] * 1e3,
        ))
    return pd.DataFrame(rows)


def damper_cap(frequency: int, hold_overrides: tuple = ()) -> float:
    """Steady shortening velocity (cm/s) at zero load with the CE at its hold length: the root of
    b v = Fiso * fv(v)/fv(0) (PE ignored) -- what the damper allows the thesis protocol at best."""
    fiso = fmax(frequency, hold_overrides)
    b = resolve()["pe_damping"]
    return 100.0 * brentq(lambda vv: b * vv - fiso * float(fv(frequency, vv * 100.0) / fv(frequency, 0.0)), 0.0, 1.0)


# ----------------------------------------------------------------------------------------------
# report


#: Perturbations of what the inversion is told (:func:`sensitivity`): parameter errors and
#: white noise (m, rms) on the total length, seed 0.
PERTURBATIONS: Mapping[str, dict] = {
    "pe_damping +10 %": dict(parameters=dict(pe_damping=1.1)),
    "se_stiffness +5 %": dict(parameters=dict(se_stiffness=1.05)),
    "length noise 0.1 nm": dict(noise_m=1e-10),
    "length noise 1 nm": dict(noise_m=1e-9),
}


def sensitivity(frequencies: tuple[int, ...] = (100, 20)) -> pd.DataFrame:
    """rms fv error of our inversion when it is told a wrong parameter or sees a noisy length
    (same samples and truth as the unperturbed inversion), both protocols."""
    rng = np.random.default_rng(0)
    rows = []
    for protocol, runs in (("thesis", thesis_runs()), ("wide", wide_protocol())):
        for f in frequencies:
            sel = [r for r in runs if r.frequency == f]
            for label, pert in PERTURBATIONS.items():
                errs = []
                for r in sel:
                    full = reconstruct_run(r)
                    used = full["used"].to_numpy()
                    p = dict(r.frame.attrs["musclepipe"]["parameters"])
                    for name, factor in pert.get("parameters", {}).items():
                        p[name] *= factor
                    obs = observed_signals(r.frame, r.load)
                    if "noise_m" in pert:
                        obs["total_length_mm"] += rng.normal(0.0, pert["noise_m"] * 1e3, len(obs))
                    rec = reconstruct(obs, f, r.load, p)
                    truth = fv(f, full["ce_velocity_filtered_cm_s"].to_numpy()[used])
                    errs.append((rec["fv_estimate"].to_numpy()[used] - truth) / fv(f, 0.0))
                rows.append(dict(protocol=protocol, frequency_hz=f, perturbation=label,
                                 fv_rms_error=_rms(np.concatenate(errs))))
    return pd.DataFrame(rows)


def _pct(x: float, nd: int = 1) -> str:
    return "nan" if not np.isfinite(x) else f"{100 * x:.{nd}f} %"


def _method_table(table: pd.DataFrame, methods: Sequence[str], cell: Callable[[pd.Series], str]) -> list[str]:
    freqs = [f for f in THESIS_FREQUENCIES_HZ if f in set(table.frequency_hz)]
    lines = ["| method | " + " | ".join(f"{f} Hz" for f in freqs) + " |", "|---|" + "---|" * len(freqs)]
    for m in methods:
        cells = []
        for f in freqs:
            r = table[(table.method == m) & (table.frequency_hz == f)]
            cells.append(cell(r.iloc[0]) if len(r) else "")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return lines + [""]


OURS_METHODS = ("ours-thesis-protocol", "ours-wide-protocol")


def notes_markdown(table: pd.DataFrame | None = None, diag: pd.DataFrame | None = None,
                   sens: pd.DataFrame | None = None) -> str:
    table = quick_release_table() if table is None else table
    diag = diagnosis() if diag is None else diag
    sens = sensitivity() if sens is None else sens
    out: list[str] = []
    A = out.append
    A("# Quick release (Model 9): the thesis's methods, why they fail, and ours\n")
    A("Generated by `musclepipe.analysis.quickrelease.write_report(dir)` (`python -m musclepipe.analysis.quickrelease reports`); "
      "every number below comes from `musclepipe.simulate` runs of Model 9 (thesis parameters). "
      "Table: `quick_release.csv` = `quick_release_table()`; diagnosis: `diagnosis()`, `damper_cap(f)`; "
      "robustness: `sensitivity()`. Tests: `python -m pytest tests/test_quickrelease.py -q`.\n")
    A("## Protocols\n")
    A(f"* **thesis** (`thesis_runs()`): hold 1 s at 50 mm, release against ef = q Fmax, "
      f"q = {', '.join(f'{q:g}' for q in LOAD_FRACTIONS)}; Fmax = `saturation_point` of the run "
      "(Table 5.5, computed). 2 s runs, 7 loads x 5 frequencies.")
    lens = ", ".join(f"{f} Hz {optimal_hold_length(f) * 1e3:.2f} mm" for f in THESIS_FREQUENCIES_HZ)
    A("* **wide** (ours, `wide_protocol()`): same timing, but the muscle is held at the length that puts the CE "
      f"at Lo = 40 mm during the hold (`ce_initial_length` = {lens}; `optimal_hold_length(f)`, Brent on "
      "`ending_point`), and released against ef = Fiso - b u, b = 49 N s/m, "
      f"u = {', '.join(f'{u:g}' for u in WIDE_U_M_S)} m/s (12 loads; Fiso = the hold's saturation point). "
      "ef > Fiso lengthens the CE; ef < 0 is an *assisting* load (a push, which the model's linear tendons "
      "transmit) -- not a physiological weight in a pan, but the only constant-load way to make this CE shorten "
      "fast, see the damper cap below.\n")
    A("## Results: rms error in fv (fraction of fv(0))\n")
    A("Thesis methods: rms over the 7 loads of F/Fmax - fv(44 v/Vmax)/fv(0), Vmax = the method's largest initial "
      "slope (the thesis's normalisation and comparison). Ours: rms over every used sample of "
      "(fv estimate - fv(vf))/fv(0), vf = the reconstructed filtered CE velocity. `upper`/`middle`: point set; "
      "`exp1` a e^(bt), `exp` a e^(bt)+c, `power` a t^b, `poly3` cubic, `exp2` a e^(bt)+c e^(dt), each through "
      "the first four points, slope at the first; `derivative`: max negative d(total length)/dt.\n")
    methods = list(THESIS_METHODS) + list(OURS_METHODS)
    out += _method_table(table, methods, lambda r: _pct(r.fv_rms_error, 2 if r.method.startswith("ours") else 1))
    A("Velocity range (cm/s, positive = shortening): ours -- the filtered CE velocity over the used samples, "
      "i.e. the range the protocol explores; thesis methods -- the velocities they report:\n")
    out += _method_table(table, methods, lambda r: f"{r.v_min_cm_s:.2f} .. {r.v_max_cm_s:.2f}")
    ok = bool((table[table.method.isin(OURS_METHODS)][["fv_rms_error", "fv_rms_error_binned"]] <= TARGET_RMS).all().all())
    A(f"Ours in detail (target: <= {_pct(TARGET_RMS, 0)} rms over the explored range -- "
      f"{'met at every frequency, both protocols' if ok else 'NOT met everywhere'}; `binned`: the mean estimate in "
      "20 equal velocity bins of >= 20 samples, rms over bins, i.e. uniform weight over the range):\n")
    A("| method | f (Hz) | used samples | v range (cm/s) | rms, samples | rms, binned |")
    A("|---|---|---|---|---|---|")
    for r in table[table.method.isin(OURS_METHODS)].itertuples():
        A(f"| {r.method} | {r.frequency_hz} | {r.n_points} | {r.v_min_cm_s:.2f} .. {r.v_max_cm_s:.2f} "
          f"| {_pct(r.fv_rms_error, 3)} | {_pct(r.fv_rms_error_binned, 3)} |")
    A("")
    A("## What each piece of model knowledge is worth (ablations of our inversion)\n")
    A("Our inversion with one piece dropped (`ABLATIONS`; same samples): `no-filter` reads fv at the "
      "instantaneous CE velocity, `no-damper` / `no-pe` leave the damper's / PE's force in the CE force, "
      "`no-fl` assumes fl at its peak (CE at Lo). rms fv error:\n")
    abl = [m for m in table.method.unique() if m.startswith("ablation-")]
    out += _method_table(table, abl, lambda r: _pct(r.fv_rms_error))
    A("## Why the thesis's methods fail (thesis protocol, smallest load 0.05 Fmax; `diagnosis()`)\n")
    A("| f (Hz) | Fmax (N) | CE at release (mm, L/Lo) | fl/peak | PE at release (N, of tendon force) "
      "| CE shortening in 50 ms (mm) -> fl/peak | 1st middle point (ms) | v / vf there (cm/s) "
      "| fv applied / fv(v), norm. | damper, PE share of CE force: there; mean 0-50 ms | tendon share of 1st swing "
      "| derivative method (cm/s) | period (ms) |")
    A("|" + "---|" * 13)
    for d in diag.itertuples():
        A(f"| {d.frequency_hz} | {d.fmax_N:.3f} | {d.ce_length_release_mm:.2f}, {d.ce_ratio_release:.3f} "
          f"| {d.fl_release_rel_peak:.3f} | {d.pe_force_release_N:+.3f}, {_pct(d.pe_share_of_tendon_force)} "
          f"| {d.ce_shortening_50ms_mm:.2f} -> {d.fl_rel_peak_50ms:.3f} | {d.t_first_middle_ms:.1f} "
          f"| {d.v_first_middle_cm_s:.2f} / {d.vf_first_middle_cm_s:.2f} | {d.fv_applied_first_middle:.3f} / "
          f"{d.fv_at_unfiltered_v:.3f} | {_pct(d.damper_share_of_ce_force_first_middle, 0)}, "
          f"{_pct(d.pe_share_of_ce_force_first_middle, 0)}; {_pct(d.damper_share_of_ce_force_50ms, 0)}, "
          f"{_pct(d.pe_share_of_ce_force_50ms, 0)} | {_pct(d.tendon_share_of_first_swing, 0)} "
          f"| {d.derivative_velocity_cm_s:.1f} | {d.oscillation_period_ms:.1f} |")
    A("")
    o_t = table[table.method == "ours-thesis-protocol"].set_index("frequency_hz")
    caps = ", ".join(f"{f} Hz {damper_cap(f):.2f} ({o_t.loc[f].v_max_cm_s:.2f})" for f in THESIS_FREQUENCIES_HZ)
    A("Damper cap (`damper_cap(f)`: the root of b v = Fmax fv(v)/fv(0), an estimate -- PE and the fall of fl "
      "ignored -- of the steady zero-load shortening velocity the 49 N s/m parallel damper leaves the CE after the "
      "thesis's hold; in brackets the largest filtered velocity the thesis protocol actually reaches, cm/s): "
      f"{caps}.\n")
    A(diagnosis_paragraph(table, diag))
    A("## Limits of our inversion (`sensitivity()`)\n")
    A("It inverts the documented model exactly, so it needs the documented parameters and a clean record: it "
      "differentiates the total length four times (the CE force enters Body3's position through two "
      "mass-spring stages). Same samples, rms fv error when the inversion is told a wrong parameter or the "
      "length carries white noise:\n")
    A("| protocol | f (Hz) | " + " | ".join(PERTURBATIONS) + " |")
    A("|---|---|" + "---|" * len(PERTURBATIONS))
    for (pr, f), g in sens.groupby(["protocol", "frequency_hz"], sort=False):
        A(f"| {pr} | {f} | " + " | ".join(_pct(g.set_index('perturbation').loc[k, 'fv_rms_error']) for k in PERTURBATIONS) + " |")
    A("")
    A("So it is a proof that the simulated signals contain the implemented fv and of what has to be undone to "
      "get it back (filter, damper, PE, fl, tendon and load dynamics), not a laboratory procedure.\n")
    return "\n".join(out) + "\n"


def diagnosis_paragraph(table: pd.DataFrame | None = None, diag: pd.DataFrame | None = None) -> str:
    """The diagnosis with numbers, ready for a README."""
    table = quick_release_table() if table is None else table
    diag = diagnosis() if diag is None else diag
    d = diag.set_index("frequency_hz")
    d100 = d.loc[100]
    th = table[table.method.isin(THESIS_METHODS)]
    best = th.loc[th.fv_rms_error.idxmin()]
    o_t = table[table.method == "ours-thesis-protocol"]
    o_w = table[table.method == "ours-wide-protocol"]
    ab = table[table.method.str.startswith("ablation-") & (table.protocol == "thesis")]

    def abl(name: str, f: int = 100) -> float:
        return float(ab[(ab.method == f"ablation-{name}-thesis-protocol") & (ab.frequency_hz == f)].fv_rms_error.iloc[0])

    return (
        "**Diagnosis.** The thesis's quick-release methods read the motion of Body3 on the tendons, not the CE, and "
        "the CE they should reveal is not governed by fv alone. "
        f"(1) *Force-length:* the hold stretches both tendons, so at release the CE is not at Lo but at "
        f"{d100.ce_length_release_mm:.2f} mm at 100 Hz (L/Lo = {d100.ce_ratio_release:.3f}, fl = "
        f"{d100.fl_release_rel_peak:.3f} of its peak; {d.loc[80].ce_ratio_release:.3f}, {d.loc[60].ce_ratio_release:.3f}, "
        f"{d.loc[40].ce_ratio_release:.3f}, {d.loc[20].ce_ratio_release:.3f} Lo at 80, 60, 40, 20 Hz), on the ascending "
        f"limb, and it shortens {d100.ce_shortening_50ms_mm:.2f} mm more in the first 50 ms (0.05 Fmax), where fl is "
        f"{d100.fl_rel_peak_50ms:.3f} of peak: the post-release force drop is force-length as much as force-velocity "
        f"(leaving fl out of our inversion costs {_pct(abl('no-fl'))} rms at 100 Hz). "
        f"(2) *PE and damper:* the tendon stretch compresses the PE, which pushes with {_pct(-d100.pe_share_of_tendon_force)} "
        f"of the tendon force at every frequency (2 k_PE/k_SE; {d100.pe_force_release_N:+.2f} N of "
        f"{d100.fmax_N:.2f} N at 100 Hz, so the CE must make {1 - d100.pe_share_of_tendon_force:.3f} Fmax), and once the "
        f"CE shortens, the compressed PE and the 49 N s/m parallel damper absorb "
        f"{_pct(-d100.pe_share_of_ce_force_50ms, 0)} and {_pct(d100.damper_share_of_ce_force_50ms, 0)} of the CE force "
        f"(means over the first 50 ms at 100 Hz; {_pct(-d.loc[20].pe_share_of_ce_force_50ms, 0)} and "
        f"{_pct(d.loc[20].damper_share_of_ce_force_50ms, 0)} at 20 Hz; the damper alone "
        f"{_pct(d100.damper_share_of_ce_force_first_middle, 0)} at the first middle point): only "
        f"{_pct(1 + d100.pe_share_of_ce_force_50ms - d100.damper_share_of_ce_force_50ms, 0)} of the CE force reaches the "
        f"tendon, and the CE velocity is set by the damper and the PE rather than by the load. The damper also caps the "
        f"steady unloaded shortening speed at about {damper_cap(100):.1f} cm/s at 100 Hz and "
        f"{damper_cap(20):.2f} cm/s at 20 Hz, so loads 0 < ef < Fmax can only explore 0 .. "
        f"{o_t.set_index('frequency_hz').loc[100].v_max_cm_s:.1f} cm/s (100 Hz) to 0 .. "
        f"{o_t.set_index('frequency_hz').loc[20].v_max_cm_s:.2f} cm/s (20 Hz) of the 44 cm/s table. "
        f"(3) *Filter lag:* fv sees a 50 ms moving average ({d100.filter_delay_ms:.2f} ms delay), longer than the "
        f"{d100.oscillation_period_ms:.1f} ms post-release oscillation: at the first middle point "
        f"({d100.t_first_middle_ms:.1f} ms after release, where the thesis's preferred method reads its slope) the CE "
        f"shortens at {d100.v_first_middle_cm_s:.1f} cm/s but fv is fed {d100.vf_first_middle_cm_s:.2f} cm/s and applies "
        f"{d100.fv_applied_first_middle:.3f} fv(0) instead of {d100.fv_at_unfiltered_v:.3f} (reading fv at the unfiltered "
        f"velocity costs our inversion {_pct(abl('no-filter'))}). (4) *Tendons:* {_pct(d100.tendon_share_of_first_swing, 0)} "
        f"of the first {d100.first_swing_mm:.1f} mm drop of total length is tendon recoil, so the slopes are those of "
        f"Body3's {d100.oscillation_period_ms:.0f} ms mass-spring oscillation; the derivative method reads "
        f"{d100.derivative_velocity_cm_s:.0f} cm/s at 100 Hz, three times Vmax = 44 cm/s. Result: the 11 thesis method "
        f"variants have rms fv errors of {_pct(th.fv_rms_error.min())} (best: {best.method}, {best.frequency_hz} Hz) to "
        f"{_pct(th.fv_rms_error.max())}, median {_pct(th.fv_rms_error.median())}. Inverting the documented model instead "
        "-- tendon force from the load and Body3's acceleration, Body2 from the tendon stiffness, Body1 from the "
        "momentum of the two muscle bodies, the PE and damper forces subtracted, the twitch drive and fl at the "
        "reconstructed CE length divided out, and fv compared at the documented 50 ms filtered velocity -- recovers "
        f"the implemented fv to <= {_pct(o_t.fv_rms_error.max(), 3)} rms on the thesis protocol, over the "
        f"{o_t.v_min_cm_s.min():.2f} .. {o_t.v_max_cm_s.max():.2f} cm/s it explores, and to <= {_pct(o_w.fv_rms_error.max(), 3)} "
        f"on our wide protocol (CE held at Lo, assisting and above-isometric loads), which explores at least "
        f"{o_w.v_min_cm_s.max():.1f} .. {o_w.v_max_cm_s.min():.1f} cm/s at every frequency.\n"
    )


#: What :func:`write_report` writes (``musclepipe report --quick-release DIR`` reads the CSVs).
TABLE_CSV = "quick_release.csv"
DIAGNOSIS_CSV = "quick_release_diagnosis.csv"
NOTES_MD = "quick_release_notes.md"


def write_report(directory: str | Path = "reports") -> dict[str, Path]:
    """Write the method table, the diagnosis and the notes into ``directory``."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    table = quick_release_table()
    csv = d / TABLE_CSV
    table.to_csv(csv, index=False, float_format="%.10g")
    diag = d / DIAGNOSIS_CSV
    diagnosis().to_csv(diag, index=False, float_format="%.10g")
    md = d / NOTES_MD
    md.write_text(notes_markdown(table))
    return {"csv": csv, "diagnosis": diag, "notes": md}


if __name__ == "__main__":  # pragma: no cover
    print("\n".join(str(p) for p in write_report(sys.argv[1] if len(sys.argv) > 1 else "reports").values()))
