"""The compiled hybrid integrator (numba, ``cache=True``).

What it integrates (SPEC §1-§7): Body1 and Body2 (half the muscle mass each) joined by the CE in
parallel with the PE spring and damper (and, in Models 5-8, the spindle chain); tendons to
Ground1 and to Ground2 or Body3; Body3 pulled by the constant load ``ef``.

Hybrid semantics, as the Simulink models have them (§4.3.2.2, Appendix C):

* The CE velocity (and the spindle SE velocity) is sampled by a zero-order hold every
  ``filter_period`` and passed to an equal-weight ``filter_taps`` moving average with zero
  initial history; the filter output, hence fv and the Ia rate, is held between sample hits.
* Between sample hits the mechanics is continuous.  Stimuli (rising zero crossings of the
  stimulus sine, a sawtooth reset of the twitch h(tau)) and the quick-release instant are
  located exactly: an interval holding one is split there, so the 60 Hz train (not on the
  1e-4 s grid) costs no accuracy.

Scheme: classical RK4 with ``n_sub`` equal steps per sample interval.  Why not RK4 with one
step: with pe_damping = 500 N s/m the relative mode of Body1/Body2 has an eigenvalue of about
-4 b / m = -1e5 1/s, far outside RK4's stability interval (|h lambda| < 2.78) at h = 1e-4 s.
Why not an implicit scheme: the system is small and only mildly stiff, and the held inputs
change every 1e-4 s anyway, so a fixed explicit step chosen from the parameters' fastest time
scale (:func:`musclepipe.solve.auto_substeps`, |h lambda| <= 1) is stable, keeps fourth order
(measured in the tests) and is several times faster than a Newton iteration per step.  The
spindle's 0.002 g nodes are treated as massless (force balance along the chain, SPEC §6): the
pole length is then a first-order state (algebraic when its damping is 0) and the hard stop of
Model 8 a kink in the chain's force law, both integrated with the same RK4 step.

Work terms (CE, load) and dissipation (PE damper, spindle pole damper) are integrated as extra
states inside the same RK4 steps, so the energy balance is checked to the scheme's accuracy
rather than to that of a quadrature of sampled output.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Kernel order of the per-run parameter vector (names from :mod:`musclepipe.parameters`).
LAYOUT = (
    "muscle_mass", "load_mass", "se_stiffness", "se_rest_length", "pe_stiffness", "pe_damping",
    "pe_rest_length", "ce_initial_length", "ce_optimal_length", "newtons_per_gram", "twitch_a1",
    "twitch_tau1", "twitch_a2", "twitch_tau2", "filter_taps", "filter_period", "release_time",
    "spindle_tissue_stiffness", "spindle_tissue_rest_length", "spindle_pe_stiffness",
    "spindle_pe_damping", "spindle_pe_rest_length", "spindle_pe_initial_length",
    "spindle_se_stiffness", "spindle_se_rest_length", "spindle_se_stop_length",
    "reflex_velocity_gain", "reflex_velocity_exponent", "reflex_length_gain", "reflex_mean_rate",
    "reflex_reference_length",
)
(MM, ML, KSE, SE0, KPE, BPE, PE0, CE0, LO, GAIN, A1, T1, A2, T2, TAPS, DT, TREL,
 KT, LT0, KP, BP, LP0, LPI, KSS, LS0, LSTOP, RVG, RVE, RLG, RMR, RREF) = range(len(LAYOUT))

#: Output columns of the kernel, SI units (the DataFrame converts to the thesis's units).
COLUMNS = (
    "total_length_m", "ce_length_m", "ce_velocity_m_s", "ce_velocity_filtered_m_s", "se_force_N",
    "se_left_force_N", "ce_force_N", "fv_factor", "fl_factor", "spindle_se_length_m",
    "spindle_force_N", "spindle_se_velocity_filtered_m_s", "ia_rate_hz", "stimulus_frequency_hz",
    "work_ce_J", "work_load_J", "dissipated_J", "stored_energy_change_J", "stimulus_count",
)
NCOL = len(COLUMNS)
NSTATE = 11  # x1 v1 x2 v2 x3 v3 lp | W_ce W_load D_pe D_pole

END_FIXED, END_FREE, END_HELD = 0, 1, 2
STATUS_OK, STATUS_DIVERGED = 0, 1

_SNAP = 1e-9


# Derived per-run constants computed once in the prologue (row index into ``D``).
(D_INV_M, D_INV_ML, D_INV_LO, D_Q1, D_Q2, D_HS, D_KT2, D_C, D_Q1F, D_Q2F, D_HSF) = range(11)
ND = 11


@njit(cache=True, error_model="numpy")
def _fv(v, fvx, fvy, n, j):
    """Force-velocity factor, linear interpolation and extrapolation (Simulink Interp-Extrap)."""
    i = 0
    if v >= fvx[j, n - 2]:
        i = n - 2
    else:
        while i < n - 2 and v >= fvx[j, i + 1]:
            i += 1
    return fvy[j, i] + (v - fvx[j, i]) * (fvy[j, i + 1] - fvy[j, i]) / (fvx[j, i + 1] - fvx[j, i])


#: Positions in the constants tuple of :func:`_consts` (scalars only, so the step loop holds
#: them in registers and touches no array).
(C_GAIN, C_KPE, C_PE0, C_B, C_KSE, C_SE0, C_IM, C_IML, C_ILO, C_A1, C_A2, C_BP, C_KT2, C_CSP,
 C_KSS, C_KP, C_LP0, C_LS0, C_LSTOP, C_LT0, C_FL) = range(21)


@njit(cache=True, inline="always", error_model="numpy")
def _consts(P, D, fly, j):
    """Run j's constants as one tuple of scalars; the nine fl nodes come last."""
    return (P[GAIN, j], P[KPE, j], P[PE0, j], P[BPE, j], P[KSE, j], P[SE0, j], D[D_INV_M, j],
            D[D_INV_ML, j], D[D_INV_LO, j], P[A1, j], P[A2, j], P[BP, j], D[D_KT2, j], D[D_C, j],
            P[KSS, j], P[KP, j], P[LP0, j], P[LS0, j], P[LSTOP, j], P[LT0, j],
            fly[j, 0], fly[j, 1], fly[j, 2], fly[j, 3], fly[j, 4], fly[j, 5], fly[j, 6], fly[j, 7],
            fly[j, 8])


@njit(cache=True, inline="always", error_model="numpy")
def _fl(r, c):
    """Force-length factor: linear in the nine nodes 0.6..1.4, zero outside (Fig. 4.29).
    The node pair is picked by a chain of selects on constant tuple positions (no memory)."""
    if r < 0.6 or r > 1.4:
        return 0.0
    s = min((r - 0.6) * 10.0, 7.999999999)
    i = int(s)
    w = s - i
    lo, hi = c[C_FL], c[C_FL + 1]
    if i == 1:
        lo, hi = c[C_FL + 1], c[C_FL + 2]
    elif i == 2:
        lo, hi = c[C_FL + 2], c[C_FL + 3]
    elif i == 3:
        lo, hi = c[C_FL + 3], c[C_FL + 4]
    elif i == 4:
        lo, hi = c[C_FL + 4], c[C_FL + 5]
    elif i == 5:
        lo, hi = c[C_FL + 5], c[C_FL + 6]
    elif i == 6:
        lo, hi = c[C_FL + 6], c[C_FL + 7]
    elif i == 7:
        lo, hi = c[C_FL + 7], c[C_FL + 8]
    return lo + w * (hi - lo)


@njit(cache=True, inline="always", error_model="numpy")
def _spindle(L, Ldot, lp, c, has_stop):
    """Massless spindle chain between Body1 and Body2 (SPEC §6).

    Tissue springs, pole (spring + damper) and SE carry one tension T.  Returns
    (T, d lp/dt of the state, pole length, pole velocity, SE length, SE velocity).
    """
    kt2 = c[C_KT2]
    csp = c[C_CSP]
    kss = c[C_KSS]
    kp = c[C_KP]
    bp = c[C_BP]
    lp0 = c[C_LP0]
    ls0 = c[C_LS0]
    lstop = c[C_LSTOP]
    base = L - 2.0 * c[C_LT0]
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


@njit(cache=True, inline="always", error_model="numpy")
def _rhs(x1, v1, x2, v2, x3, v3, lp, hv, fvh, free, ef, c, has_fl, has_spindle, has_stop):
    """Accelerations and power terms (SPEC §1): CE, PE, damper (and spindle) between Body1 and
    Body2; tendons Ground1-Body1 and Body2-Body3 (or Ground2).  c: :func:`_consts`."""
    L = x2 - x1
    Ldot = v2 - v1
    fce = c[C_GAIN] * hv * fvh
    if has_fl:
        fce *= _fl(L * c[C_ILO], c)
    b = c[C_B]
    tm = fce + c[C_KPE] * (L - c[C_PE0]) + b * Ldot
    lpd = 0.0
    ppole = 0.0
    if has_spindle:
        ts, lpd, _, lpv, _, _ = _spindle(L, Ldot, lp, c, has_stop)
        tm += ts
        ppole = c[C_BP] * lpv * lpv
    tl = c[C_KSE] * (x1 - c[C_SE0])
    tr = c[C_KSE] * (x3 - x2 - c[C_SE0])
    im = c[C_IM]
    a3 = (ef - tr) * c[C_IML] * free
    dx3 = v3 * free
    return (v1, (tm - tl) * im, v2, (tr - tm) * im, dx3, a3, lpd,
            -fce * Ldot, ef * dx3, b * Ldot * Ldot, ppole)


@njit(cache=True, inline="always", error_model="numpy")
def _rk4(x1, v1, x2, v2, x3, v3, lp, hs, e1, e2, q1, q2, fvh, free, ef, c, has_fl, has_spindle,
         has_stop):
    """One RK4 step of length hs for run j; returns the increments of the 11 states.  The
    twitch exponentials at the stage times are e * q**(0, 1, 1, 2) with q = exp(-hs/(2 tau))."""
    a1 = c[C_A1]
    a2 = c[C_A2]
    h0 = a1 * e1 - a2 * e2
    hm = a1 * e1 * q1 - a2 * e2 * q2
    h1 = a1 * e1 * q1 * q1 - a2 * e2 * q2 * q2
    hh = 0.5 * hs
    k1 = _rhs(x1, v1, x2, v2, x3, v3, lp, h0, fvh, free, ef, c, has_fl, has_spindle, has_stop)
    k2 = _rhs(x1 + hh * k1[0], v1 + hh * k1[1], x2 + hh * k1[2], v2 + hh * k1[3], x3 + hh * k1[4],
              v3 + hh * k1[5], lp + hh * k1[6], hm, fvh, free, ef, c, has_fl, has_spindle, has_stop)
    k3 = _rhs(x1 + hh * k2[0], v1 + hh * k2[1], x2 + hh * k2[2], v2 + hh * k2[3], x3 + hh * k2[4],
              v3 + hh * k2[5], lp + hh * k2[6], hm, fvh, free, ef, c, has_fl, has_spindle, has_stop)
    k4 = _rhs(x1 + hs * k3[0], v1 + hs * k3[1], x2 + hs * k3[2], v2 + hs * k3[3], x3 + hs * k3[4],
              v3 + hs * k3[5], lp + hs * k3[6], h1, fvh, free, ef, c, has_fl, has_spindle, has_stop)
    w = hs / 6.0
    return (w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
            w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
            w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
            w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
            w * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6]),
            w * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7]),
            w * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8]),
            w * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9]),
            w * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10]))


@njit(cache=True, error_model="numpy")
def _advance(S, j, t0, t1, n_steps, E, fvh, free, ef, P, D, c, has_fl, has_spindle, has_stop):
    """Integrate run j over [t0, t1] (no event inside) with n_steps equal RK4 steps; E[0:2, j]
    are the twitch exponentials exp(-(t - t_stim)/tau) at t0 and are advanced to t1."""
    hs = (t1 - t0) / n_steps
    if hs == D[D_HS, j]:
        q1 = D[D_Q1, j]
        q2 = D[D_Q2, j]
    elif hs == D[D_HSF, j]:
        q1 = D[D_Q1F, j]
        q2 = D[D_Q2F, j]
    else:
        q1 = math.exp(-0.5 * hs / P[T1, j])
        q2 = math.exp(-0.5 * hs / P[T2, j])
    e1 = E[0, j]
    e2 = E[1, j]
    x1, v1, x2, v2, x3, v3, lp = S[0, j], S[1, j], S[2, j], S[3, j], S[4, j], S[5, j], S[6, j]
    w1, w2, w3, w4 = S[7, j], S[8, j], S[9, j], S[10, j]
    for _ in range(n_steps):
        d = _rk4(x1, v1, x2, v2, x3, v3, lp, hs, e1, e2, q1, q2, fvh, free, ef, c, has_fl,
                 has_spindle, has_stop)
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
    S[0, j], S[1, j], S[2, j], S[3, j], S[4, j], S[5, j], S[6, j] = x1, v1, x2, v2, x3, v3, lp
    S[7, j], S[8, j], S[9, j], S[10, j] = w1, w2, w3, w4
    E[0, j] = e1
    E[1, j] = e2


@njit(cache=True, error_model="numpy")
def _snap(p):
    r = math.floor(p + 0.5)
    if abs(p - r) <= _SNAP * max(1.0, abs(p)):
        return r
    return p


@njit(cache=True, error_model="numpy")
def _negative(p):
    """Is sin(2 pi p) < 0 (p already snapped)?"""
    return p - math.floor(p) > 0.5


@njit(cache=True, error_model="numpy")
def _energy(S, j, P, c, has_spindle, has_stop):
    """Kinetic + elastic energy of run j (J)."""
    x1, v1, x2, v2, x3, v3, lp = S[0, j], S[1, j], S[2, j], S[3, j], S[4, j], S[5, j], S[6, j]
    kse = P[KSE, j]
    s0 = P[SE0, j]
    L = x2 - x1
    e = 0.25 * P[MM, j] * (v1 * v1 + v2 * v2) + 0.5 * P[ML, j] * v3 * v3
    e += 0.5 * kse * ((x1 - s0) ** 2 + (x3 - x2 - s0) ** 2) + 0.5 * P[KPE, j] * (L - P[PE0, j]) ** 2
    if has_spindle:
        ts, _, lpa, _, ls, _ = _spindle(L, v2 - v1, lp, c, has_stop)
        e += ts * ts / (2.0 * c[C_KT2]) + 0.5 * P[KSS, j] * (ls - P[LS0, j]) ** 2
        e += 0.5 * P[KP, j] * (lpa - P[LP0, j]) ** 2
    return e


#: Every function compiles with error_model="numpy": a float division by zero gives inf/nan
#: (caught by the divergence check) instead of a Python exception, which removes a branch from
#: every division (1.9x on the step loop of an experimental run-interleaved kernel; within noise
#: for Model 4 here).  Parameters are validated before the kernel runs.
#: Compile-time flags: numba specialises on argument types, and the length of a tuple is part of
#: its type, so ``()`` / ``(1,)`` make a part absent / present in the machine code itself.  Each
#: model thus gets a kernel without the branches of the parts it lacks (measured 1.4-1.7x faster
#: than testing run-time booleans in the RK4 stages).
ON = (1,)
OFF = ()


def flag(value: bool):
    return ON if value else OFF


@njit(cache=True, error_model="numpy")
def run_batch(P, ef_all, f_all, fvx, fvy, fvn, fly, n_sub_all, n_fine_all, fine_all, n_samples, fv_t,
              fl_t, spindle_t, stop_t, has_reflex, end_mode, single_twitch, integrated_phase, out,
              status, fail_time):
    """Simulate R runs of one model for n_samples sample hits each (t = k * filter_period).

    P (len(LAYOUT), R) parameters; ef_all, f_all (R,) load (N) and base frequency (Hz); fv
    tables (R, nodes) with node counts fvn; fl tables (R, 9); per run (R,) int arrays:
    n_sub_all RK4 steps per interval, n_fine_all steps in the first ``fine_all`` intervals
    after a stimulus (the CE force jumps
    there and excites the fast damper mode, see :func:`musclepipe.solve.fine_window`);
    fv_t .. stop_t: :data:`ON` / :data:`OFF` for the model's parts.
    Writes out (R, NCOL, n_samples); status[j] = 1 and fail_time[j] when run j diverged.
    Runs are simulated one after the other (interleaving them in the sample loop measured
    slower: the per-run state no longer stays in registers).
    """
    has_fv = len(fv_t) > 0
    has_fl = len(fl_t) > 0
    has_spindle = len(spindle_t) > 0
    has_stop = len(stop_t) > 0
    R = P.shape[1]
    S = np.zeros((NSTATE, R))
    D = np.zeros((ND, R))
    E = np.ones((2, R))
    maxtaps = 1
    for j in range(R):
        maxtaps = max(maxtaps, int(P[TAPS, j]))
    buf_v = np.zeros((R, maxtaps))
    buf_s = np.zeros((R, maxtaps))
    sum_v = np.zeros(R)
    sum_s = np.zeros(R)
    slot = np.zeros(R, dtype=np.int64)
    phi_prev = np.zeros(R)  # phase at the end of the previous interval (0: stimulus at t = 0)
    nstim = np.zeros(R)
    since = np.zeros(R, dtype=np.int64)  # intervals since the last stimulus
    released = np.zeros(R, dtype=np.bool_)
    e0 = np.zeros(R)
    for j in range(R):
        dt = P[DT, j]
        hs = dt / n_sub_all[j]
        D[D_INV_M, j] = 2.0 / P[MM, j]
        D[D_INV_ML, j] = 1.0 / P[ML, j]
        D[D_INV_LO, j] = 1.0 / P[LO, j]
        D[D_HS, j] = hs
        D[D_Q1, j] = math.exp(-0.5 * hs / P[T1, j])
        D[D_Q2, j] = math.exp(-0.5 * hs / P[T2, j])
        D[D_HSF, j] = dt / n_fine_all[j]
        D[D_Q1F, j] = math.exp(-0.5 * D[D_HSF, j] / P[T1, j])
        D[D_Q2F, j] = math.exp(-0.5 * D[D_HSF, j] / P[T2, j])
        D[D_KT2, j] = 0.5 * P[KT, j]
        D[D_C, j] = 1.0 / D[D_KT2, j] + 1.0 / P[KSS, j]
        S[0, j] = P[SE0, j]
        S[2, j] = P[SE0, j] + P[CE0, j]
        S[4, j] = 2.0 * P[SE0, j] + P[CE0, j]
        S[6, j] = P[LPI, j]
        e0[j] = _energy(S, j, P, _consts(P, D, fly, j), has_spindle, has_stop)
        status[j] = STATUS_OK
        fail_time[j] = np.nan
    for j in range(R):
        c = _consts(P, D, fly, j)
        for k in range(n_samples):
            dt = P[DT, j]
            t = k * dt
            ef = ef_all[j]
            if end_mode == END_HELD and not released[j] and t >= P[TREL, j] - _SNAP * dt:
                released[j] = True
            free = 1.0 if end_mode == END_FREE or released[j] else 0.0
            # --- sample hit: ZOH + moving average of the CE velocity (and spindle SE velocity)
            L = S[2, j] - S[0, j]
            Ldot = S[3, j] - S[1, j]
            vce = -Ldot
            taps = int(P[TAPS, j])
            sl = slot[j]
            sum_v[j] += vce - buf_v[j, sl]
            buf_v[j, sl] = vce
            vf = sum_v[j] / taps
            fvh = _fv(vf * 100.0, fvx, fvy, fvn[j], j) if has_fv else 1.0
            ts = 0.0
            ls = np.nan
            vsf = 0.0
            ia = 0.0
            if has_spindle:
                ts, _, _, _, ls, lsd = _spindle(L, Ldot, S[6, j], c, has_stop)
                sum_s[j] += lsd - buf_s[j, sl]
                buf_s[j, sl] = lsd
                vsf = sum_s[j] / taps
                if has_reflex:
                    d_mm = (ls - P[RREF, j]) * 1000.0
                    v_mms = vsf * 1000.0
                    if d_mm > 0.0 and v_mms > 0.0:
                        ia = P[RVG, j] * v_mms ** P[RVE, j] + P[RLG, j] * d_mm + P[RMR, j]
                    elif d_mm > 0.0 and v_mms < 0.0:
                        ia = P[RLG, j] * d_mm
            slot[j] = sl + 1 if sl + 1 < taps else 0
            F = f_all[j] + ia
            # --- stimulus at the hit: the phase arrives at an integer, or (product form) jumps
            # so that the sine turns from negative to non-negative
            phi_a = phi_prev[j] if integrated_phase else _snap(F * t)
            pe = phi_prev[j]
            if k == 0:
                stim = True
            elif single_twitch:
                stim = False
            else:
                stim = pe == math.floor(pe) or (_negative(pe) and not _negative(phi_a))
            if stim:
                since[j] = 0
                nstim[j] += 1.0
                E[0, j] = 1.0
                E[1, j] = 1.0
            # --- record the sample: state at t and the inputs held over the interval from t
            hv = P[A1, j] * E[0, j] - P[A2, j] * E[1, j]
            flv = _fl(L * c[C_ILO], c) if has_fl else 1.0
            out[j, 0, k] = S[4, j]
            out[j, 1, k] = L
            out[j, 2, k] = vce
            out[j, 3, k] = vf
            out[j, 4, k] = P[KSE, j] * (S[4, j] - S[2, j] - P[SE0, j])
            out[j, 5, k] = P[KSE, j] * (S[0, j] - P[SE0, j])
            out[j, 6, k] = P[GAIN, j] * hv * fvh * flv
            out[j, 7, k] = fvh
            out[j, 8, k] = flv
            out[j, 9, k] = ls
            out[j, 10, k] = ts
            out[j, 11, k] = vsf
            out[j, 12, k] = ia
            out[j, 13, k] = F
            out[j, 14, k] = S[7, j]
            out[j, 15, k] = S[8, j]
            out[j, 16, k] = S[9, j] + S[10, j]
            out[j, 17, k] = _energy(S, j, P, c, has_spindle, has_stop) - e0[j]
            out[j, 18, k] = nstim[j]
            check = 0.0
            for i in range(NSTATE):
                check += S[i, j]
            if not math.isfinite(check):
                status[j] = STATUS_DIVERGED
                fail_time[j] = t
                for c in range(NCOL):
                    out[j, c, k:] = np.nan
                break
            if k == n_samples - 1:
                break
            # --- continuous mechanics over [t, t + dt], split at stimuli and at the release
            t_end = (k + 1) * dt
            phi_e = _snap(phi_a + F * dt) if integrated_phase else _snap(F * t_end)
            ta = t
            nsk = n_fine_all[j] if since[j] < fine_all[j] else n_sub_all[j]
            n = math.floor(phi_a) + 1.0
            trel = P[TREL, j]
            while True:
                tn = t_end
                is_stim = False
                if not single_twitch and n < phi_e:
                    tn = t + (n - phi_a) / F if integrated_phase else n / F
                    is_stim = True
                is_rel = False
                if end_mode == END_HELD and not released[j] and ta + _SNAP * dt < trel < tn - _SNAP * dt:
                    tn = trel
                    is_stim = False
                    is_rel = True
                if tn >= t_end:
                    break
                steps = max(1, int(math.ceil(nsk * (tn - ta) / dt - 1e-9)))
                _advance(S, j, ta, tn, steps, E, fvh, free, ef, P, D, c, has_fl, has_spindle, has_stop)
                ta = tn
                if is_stim:
                    since[j] = 0
                    nsk = n_fine_all[j]
                    nstim[j] += 1.0
                    n += 1.0
                    E[0, j] = 1.0
                    E[1, j] = 1.0
                # a release at (or within rounding of) the instant just reached
                if is_rel or (end_mode == END_HELD and not released[j] and trel <= ta + _SNAP * dt):
                    released[j] = True
                    free = 1.0
            if ta == t:
                _advance(S, j, t, t_end, nsk, E, fvh, free, ef, P, D, c, has_fl, has_spindle, has_stop)
            else:
                steps = max(1, int(math.ceil(nsk * (t_end - ta) / dt - 1e-9)))
                _advance(S, j, ta, t_end, steps, E, fvh, free, ef, P, D, c, has_fl, has_spindle, has_stop)
            phi_prev[j] = phi_e
            since[j] += 1
