"""The simulator's quick-release round trip (docs/spec.md §8): invert the documented model exactly.

**A verification utility, not a method.**  :func:`reconstruct` is handed every true parameter of
the run (``frame.attrs``), the fl table, the twitch law (eq. 4.1), the stimulus times and the
500-tap filter, and it differentiates noise-free samples on the solver's own grid.  That it
recovers the implemented fv shows that our equations invert as documented -- it is the named
round-trip test of the simulator (``tests/test_quickrelease_roundtrip.py``) -- not that fv can be
measured: told k_SE 1 % high, or given 1 nm of length noise, it fails (:func:`sensitivity`).  It
stays in the package because the notes and the figures show it as that check; the method an
experimenter can use (measured length and force, parameters unknown) is ``musclepipe identify``
(``docs/identify.md``), and the thesis's methods are compared in
:func:`~.scoring.quick_release_table`.

The inversion: Body3's equation gives the tendon force (tr = ef - m3 x3''); the tendon stiffness
gives Body2's position x2; the CE, PE and damper forces cancel in the momentum of Body1 + Body2,
so m (x1 + x2)'' = k (x3 - (x1 + x2)) gives x1 + x2 by filtering the total length through Body1's
oscillator (no derivative); hence the CE length and velocity.  Body2's equation gives the muscle
tension, from which the PE and damper forces are subtracted to leave the CE force; dividing by
the twitch drive gain*h(tau)*fl(L/Lo) leaves fv.  The velocity fv sees is the documented 500-tap
moving average of the reconstructed CE velocity, so the pairs (filtered velocity, fv) are compared
with the implemented table directly.  The hold phase (the filter's history) follows from the
catch force and the left/right symmetry of the held muscle.

:func:`roundtrip_table` scores it per frequency and protocol (with :data:`ABLATIONS`, what each
piece of model knowledge is worth); :func:`sensitivity` what a wrong parameter or a noisy length
costs it.
"""

from __future__ import annotations

import functools
import math
from typing import Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.signal import lfilter, savgol_filter

from musclepipe.analysis.quickrelease.runs import Release, release_index, source, thesis_runs, wide_protocol
from musclepipe.model.parameters import resolve
from musclepipe.model.relations import FL_FACTOR, fl, fv

# --- our reconstruction's numerical settings ---
SG_WINDOW = 9  # Savitzky-Golay window (samples) for the derivatives of sampled signals
SG_ORDER = 6
STIM_GUARD_S = 5e-4  # samples this close to a stimulus are not used (the CE force jumps there)
DRIVE_FLOOR = 0.05  # samples whose drive gain*h*fl is below this fraction of gain*h(0)*max fl are not used
N_BINS = 20  # velocity bins over the explored range for the binned (relation) error
MIN_PER_BIN = 20


def observed_signals(frame: pd.DataFrame, load: float) -> pd.DataFrame:
    """What an experimenter records: time, total length, and the force record -- the catch force
    (the tendon force, Fig 5.50) during the hold and the load ef after the release."""
    k = release_index(frame)
    force = frame["se_force_N"].to_numpy().copy()
    force[k:] = load
    return pd.DataFrame({"time_s": frame["time_s"].to_numpy(), "total_length_mm": frame["total_length_mm"].to_numpy(),
                         "force_N": force})


def twitch_g(p: Mapping[str, float], tau: np.ndarray) -> np.ndarray:
    """h(tau) in grams (eq. 4.1, docs/spec.md §2)."""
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


#: The round trip's rows (besides the ablations): the two protocols.
ROUNDTRIP_METHODS = ("roundtrip-thesis-protocol", "roundtrip-wide-protocol")
#: What the round trip must reach (tests/test_quickrelease_roundtrip.py): rms fv error <= 5 % of fv(0).
TARGET_RMS = 0.05
ROUNDTRIP_COLUMNS = ("method", "protocol", "frequency_hz", "n_points", "v_range_cm_s", "v_min_cm_s", "v_max_cm_s",
                     "fv_rms_error", "fv_rms_error_binned", "fmax_N")


def _roundtrip_rows(name: str, protocol: str, runs: Sequence[Release], **flags) -> list[dict]:
    s = ours_samples(runs, **flags)
    rows = []
    for f in dict.fromkeys(r.frequency for r in runs):
        sf = s[s.frequency_hz == f]
        fv0 = float(fv(f, 0.0))
        rel = binned_relation(s, f)
        rows.append(dict(
            method=name, protocol=protocol, frequency_hz=int(f), n_points=int(len(sf)),
            v_min_cm_s=float(sf.vf_cm_s.min()), v_max_cm_s=float(sf.vf_cm_s.max()),
            fv_rms_error=rms((sf.fv_estimate - sf.fv_true) / fv0),
            fv_rms_error_binned=rms((rel.fv_estimate - rel.fv_true) / fv0),
            fmax_N=float(next(r.fmax for r in runs if r.frequency == f)),
        ))
    return rows


@functools.lru_cache(maxsize=1)
def _roundtrip(src) -> pd.DataFrame:
    rows = []
    for protocol, runs in (("thesis", thesis_runs(src)), ("wide", wide_protocol(src))):
        rows += _roundtrip_rows(f"roundtrip-{protocol}-protocol", protocol, runs)
    for protocol, runs in (("thesis", thesis_runs(src)), ("wide", wide_protocol(src))):
        for name, flags in ABLATIONS.items():
            rows += _roundtrip_rows(f"ablation-{name}-{protocol}-protocol", protocol, runs, **flags)
    df = pd.DataFrame(rows)
    df["v_range_cm_s"] = df["v_max_cm_s"] - df["v_min_cm_s"]
    return df[list(ROUNDTRIP_COLUMNS)]


def roundtrip_table(src=None) -> pd.DataFrame:
    """The round trip per protocol and frequency (runs of ``src``: a RunSource or a data directory),
    and its ablations: fv_rms_error over every used sample, fv estimate against the implemented fv
    at the reconstructed filtered velocity, as a fraction of fv(0); fv_rms_error_binned the same
    over velocity bins (uniform weight over the range); v_min/max_cm_s the filtered CE velocity
    over the used samples (the range the protocol explores)."""
    return _roundtrip(source(src)).copy()


def rms(x) -> float:
    """Root mean square of the finite values (NaN when there are none)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if len(x) else math.nan


#: Perturbations of what the inversion is told (:func:`sensitivity`): parameter errors and
#: white noise (m, rms) on the total length, seed 0.
PERTURBATIONS: Mapping[str, dict] = {
    "pe_damping +10 %": dict(parameters=dict(pe_damping=1.1)),
    "se_stiffness +5 %": dict(parameters=dict(se_stiffness=1.05)),
    "length noise 0.1 nm": dict(noise_m=1e-10),
    "length noise 1 nm": dict(noise_m=1e-9),
}


def sensitivity(src=None, frequencies: tuple[int, ...] = (100, 20)) -> pd.DataFrame:
    """rms fv error of our inversion when it is told a wrong parameter or sees a noisy length
    (same samples and truth as the unperturbed inversion), both protocols."""
    src = source(src)
    rng = np.random.default_rng(0)
    rows = []
    for protocol, runs in (("thesis", thesis_runs(src)), ("wide", wide_protocol(src))):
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
                                 fv_rms_error=rms(np.concatenate(errs))))
    return pd.DataFrame(rows)
