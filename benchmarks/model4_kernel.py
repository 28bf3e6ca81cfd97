"""A specialised single-run kernel of Model 4 (not the simulator; the yardstick of
``benchmarks/bench_kernel.py``): the same physics and output as ``musclepipe.simulate(4, ...)``,
written as a plain scalar loop over the samples for this one model only (fv and fl, free end,
tetanus with the thesis's product phase, no spindle, no reflex), with everything the general
kernel decides at run time fixed here.  What ``simulate`` loses to its generality (every model,
batches in vector lanes, DataFrames) is its speed against this one.

Physics as :mod:`musclepipe.numerics.kernel` (docs/spec.md §1-§4): Body1 and Body2 (half the muscle mass
each) joined by the CE, the PE spring and damper; tendons to Ground1 and to Body3, which the
load ef pulls; the CE velocity sampled every filter_period into a ``filter_taps`` moving
average, fv held between sample hits; a stimulus at each zero crossing of sin(2 pi f t)
resets the twitch, an interval with one inside is cut there; RK4 with ``n_sub`` steps per
interval, ``FINE_FACTOR`` times finer for ``fine_window`` intervals after a stimulus.  The
formulas are written in the kernel's order, so the numbers agree with ``simulate`` bit for bit
(:func:`check`).

    python benchmarks/model4_kernel.py   # prints the largest difference from simulate
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import musclepipe as mp
from musclepipe.model.relations import FL_FACTOR, FV_FACTOR, FV_VELOCITY_CM_S
from musclepipe.numerics.solve import FINE_FACTOR, fine_window

SNAP = 1e-9


@njit(cache=True, error_model="numpy")
def _snap(p):
    r = math.floor(p + 0.5)
    return r if abs(p - r) <= SNAP * max(1.0, abs(p)) else p


@njit(cache=True, error_model="numpy")
def _fl(r, fly):
    """Force-length factor: linear in nine nodes 0.6..1.4, zero outside (§4.3.2.3, Fig. 4.29)."""
    if r < 0.6 or r > 1.4:
        return 0.0
    s = min((r - 0.6) * 10.0, 7.999999999)
    i = int(s)
    return fly[i] + (s - i) * (fly[i + 1] - fly[i])


@njit(cache=True, error_model="numpy")
def _fv(v, x, y):
    """Force-velocity factor, linear inter- and extrapolation on the nodes x (cm/s) (§4.3.2.2)."""
    i = 0
    for q in range(1, len(x) - 1):
        if v >= x[q]:
            i = q
    return y[i] + (v - x[i]) * (y[i + 1] - y[i]) / (x[i + 1] - x[i])


@njit(cache=True, error_model="numpy")
def _rhs(x1, v1, x2, v2, x3, v3, hv, fvh, c, fly):
    """Derivatives of x1 v1 x2 v2 x3 v3 and of the CE work, load work and PE dissipation."""
    gain, kpe, pe0, b, kse, se0, im, iml, ilo, ef = c
    L = x2 - x1
    Ldot = v2 - v1
    fce = gain * hv * fvh
    fce *= _fl(L * ilo, fly)
    tm = fce + kpe * (L - pe0) + b * Ldot
    tl = kse * (x1 - se0)
    tr = kse * (x3 - x2 - se0)
    return v1, (tm - tl) * im, v2, (tr - tm) * im, v3, (ef - tr) * iml, -fce * Ldot, ef * v3, b * Ldot * Ldot


@njit(cache=True, error_model="numpy")
def _steps(s, e, n, hs, q, fvh, c, fly, a12):
    """n RK4 steps of length hs of the state s (9,) and the twitch exponentials e (2,), whose
    values at the stage times are e q**(0, 1, 1, 2)."""
    x1, v1, x2, v2, x3, v3, w1, w2, w3 = s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8]
    e1, e2 = e[0], e[1]
    a1, a2 = a12
    q1, q2 = q
    hh = 0.5 * hs
    w = hs / 6.0
    for _ in range(n):
        h0 = a1 * e1 - a2 * e2
        hm = a1 * e1 * q1 - a2 * e2 * q2
        h1 = a1 * e1 * q1 * q1 - a2 * e2 * q2 * q2
        k1 = _rhs(x1, v1, x2, v2, x3, v3, h0, fvh, c, fly)
        k2 = _rhs(x1 + hh * k1[0], v1 + hh * k1[1], x2 + hh * k1[2], v2 + hh * k1[3], x3 + hh * k1[4],
                  v3 + hh * k1[5], hm, fvh, c, fly)
        k3 = _rhs(x1 + hh * k2[0], v1 + hh * k2[1], x2 + hh * k2[2], v2 + hh * k2[3], x3 + hh * k2[4],
                  v3 + hh * k2[5], hm, fvh, c, fly)
        k4 = _rhs(x1 + hs * k3[0], v1 + hs * k3[1], x2 + hs * k3[2], v2 + hs * k3[3], x3 + hs * k3[4],
                  v3 + hs * k3[5], h1, fvh, c, fly)
        x1 += w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        v1 += w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        x2 += w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        v2 += w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
        x3 += w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
        v3 += w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
        w1 += w * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6])
        w2 += w * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7])
        w3 += w * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8])
        e1 *= q1 * q1
        e2 *= q2 * q2
    s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8] = x1, v1, x2, v2, x3, v3, w1, w2, w3
    e[0], e[1] = e1, e2


@njit(cache=True, error_model="numpy")
def _energy(s, mm, ml, kse, se0, kpe, pe0):
    L = s[2] - s[0]
    en = 0.25 * mm * (s[1] * s[1] + s[3] * s[3]) + 0.5 * ml * s[5] * s[5]
    en += 0.5 * kse * ((s[0] - se0) ** 2 + (s[4] - s[2] - se0) ** 2) + 0.5 * kpe * (L - pe0) ** 2
    return en


@njit(cache=True, error_model="numpy")
def run(n_samples, dt, taps, f, nsub, nfine, fine, mm, ml, kse, se0, kpe, pe0, b, ce0, lo, gain, a1, a2, t1, t2,
        ef, fvx, fvy, fly):
    """The 19 sample columns of simulate(4, f, ef) (its units and order), (19, n_samples)."""
    out = np.empty((19, n_samples))
    c = (gain, kpe, pe0, b, kse, se0, 2.0 / mm, 1.0 / ml, 1.0 / lo, ef)
    a12 = (a1, a2)
    hsu, hsf = dt / nsub, dt / nfine
    qu = (math.exp(-0.5 * hsu / t1), math.exp(-0.5 * hsu / t2))
    qf = (math.exp(-0.5 * hsf / t1), math.exp(-0.5 * hsf / t2))
    s = np.zeros(9)  # x1 v1 x2 v2 x3 v3 | W_ce W_load D_pe
    s[0], s[2], s[4] = se0, se0 + ce0, 2.0 * se0 + ce0
    e = np.ones(2)
    e0 = _energy(s, mm, ml, kse, se0, kpe, pe0)
    ring = np.zeros(taps)
    slot, vsum, since, nstim = 0, 0.0, 0.0, 0.0
    for k in range(n_samples):
        t = k * dt
        t_end = (k + 1) * dt
        vce = -(s[3] - s[1])
        vsum = vsum + (vce - ring[slot])
        ring[slot] = vce
        slot = slot + 1 if slot + 1 < taps else 0
        vf = vsum / taps
        fvh = _fv(vf * 100.0, fvx, fvy)
        phi_a = _snap(f * t)
        if k == 0 or phi_a == math.floor(phi_a):  # a stimulus on the hit
            since = 0.0
            nstim += 1.0
            e[0] = 1.0
            e[1] = 1.0
        else:
            since += 1.0
        L = s[2] - s[0]
        flv = _fl(L * c[8], fly)
        fce = gain * (a1 * e[0] - a2 * e[1]) * fvh * flv
        out[0, k] = s[4] * 1e3
        out[1, k] = L * 1e3
        out[2, k] = vce * 1e2
        out[3, k] = vf * 1e2
        out[4, k] = kse * (s[4] - s[2] - se0)
        out[5, k] = kse * (s[0] - se0)
        out[6, k] = fce
        out[7, k] = fvh
        out[8, k] = flv
        out[9, k] = np.nan
        out[10, k] = np.nan
        out[11, k] = np.nan
        out[12, k] = 0.0
        out[13, k] = f
        out[14, k] = s[6]
        out[15, k] = s[7]
        out[16, k] = s[8]
        out[17, k] = _energy(s, mm, ml, kse, se0, kpe, pe0) - e0
        out[18, k] = nstim
        if k == n_samples - 1:
            break
        nsk = nfine if since < fine else nsub
        phi_e = _snap(f * t_end)
        n = math.floor(phi_a) + 1.0
        if not n < phi_e:  # no stimulus inside the interval
            if nsk == nsub:
                _steps(s, e, nsk, hsu, qu, fvh, c, fly, a12)
            else:
                _steps(s, e, nsk, hsf, qf, fvh, c, fly, a12)
            continue
        ta = t
        while n < phi_e:  # cut the interval at each stimulus inside it
            tn = n / f
            if tn >= t_end:
                break
            m = max(1, int(math.ceil(nsk * (tn - ta) / dt - 1e-9)))
            h = (tn - ta) / m
            _steps(s, e, m, h, (math.exp(-0.5 * h / t1), math.exp(-0.5 * h / t2)), fvh, c, fly, a12)
            ta = tn
            since = 0.0
            nsk = nfine
            nstim += 1.0
            n += 1.0
            e[0] = 1.0
            e[1] = 1.0
        m = max(1, int(math.ceil(nsk * (t_end - ta) / dt - 1e-9)))
        h = (t_end - ta) / m
        _steps(s, e, m, h, (math.exp(-0.5 * h / t1), math.exp(-0.5 * h / t2)), fvh, c, fly, a12)
    return out


def arguments(frequency: int, load: float, duration: float) -> tuple:
    """run()'s arguments for the thesis parameters (as simulate resolves them)."""
    p = mp.resolve({})
    nsub = mp.auto_substeps(p)
    dt = p["filter_period"]
    n = int(math.floor(duration / dt + 1e-9)) + 1
    return (n, dt, int(p["filter_taps"]), float(frequency), nsub, nsub * FINE_FACTOR, fine_window(p),
            p["muscle_mass"], p["load_mass"], p["se_stiffness"], p["se_rest_length"], p["pe_stiffness"],
            p["pe_rest_length"], p["pe_damping"], p["ce_initial_length"], p["ce_optimal_length"],
            p["newtons_per_gram"], p["twitch_a1"], p["twitch_a2"], p["twitch_tau1"], p["twitch_tau2"], float(load),
            np.array(FV_VELOCITY_CM_S[frequency], float), np.array(FV_FACTOR[frequency], float),
            np.array(FL_FACTOR[frequency], float))


def check(frequency: int = 100, load: float = 5.0, duration: float = 2.0) -> float:
    """The largest difference between run() and simulate(4, ...), relative to each column's range."""
    ours = run(*arguments(frequency, load, duration))
    df = mp.simulate(4, frequency, load, duration)
    worst = 0.0
    for i, col in enumerate(df.columns[1:]):
        ref = df[col].to_numpy().astype(float)
        if np.isnan(ref).all() and np.isnan(ours[i]).all():
            continue
        span = max(np.ptp(ref), abs(ref).max(), 1e-300)
        worst = max(worst, float(np.max(np.abs(ours[i] - ref)) / span))
    return worst


if __name__ == "__main__":
    for f in (100, 60):
        print(f"{f} Hz: largest difference from simulate, relative to the column's range: {check(f):.3g}")
