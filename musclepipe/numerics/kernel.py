"""The compiled hybrid integrator's parts (numba, ``cache=True``): right-hand side, RK4 step,
spindle chain, fl, energy, initial state.  The loop that drives them over the samples of a
batch of runs is :func:`musclepipe.numerics.lanes.run_lanes`.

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
scale (:func:`musclepipe.numerics.solve.auto_substeps`, |h lambda| <= 1) is stable, keeps fourth order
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

#: Kernel order of the per-run parameter vector (names from :mod:`musclepipe.model.parameters`).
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


#: Positions in the constants tuple of :func:`_consts` (scalars only, so the step loop holds
#: them in registers and touches no array).
(C_GAIN, C_KPE, C_PE0, C_B, C_KSE, C_SE0, C_IM, C_IML, C_ILO, C_A1, C_A2, C_BP, C_KT2, C_CSP,
 C_KSS, C_KP, C_LP0, C_LS0, C_LSTOP, C_LT0, C_FL) = range(21)


@njit(cache=True, error_model="numpy", forceinline=True)
def _consts(P, D, fly, j):
    """Run j's constants as one tuple of scalars; the nine fl nodes come last."""
    return (P[GAIN, j], P[KPE, j], P[PE0, j], P[BPE, j], P[KSE, j], P[SE0, j], D[D_INV_M, j],
            D[D_INV_ML, j], D[D_INV_LO, j], P[A1, j], P[A2, j], P[BP, j], D[D_KT2, j], D[D_C, j],
            P[KSS, j], P[KP, j], P[LP0, j], P[LS0, j], P[LSTOP, j], P[LT0, j],
            fly[j, 0], fly[j, 1], fly[j, 2], fly[j, 3], fly[j, 4], fly[j, 5], fly[j, 6], fly[j, 7],
            fly[j, 8])


@njit(cache=True, error_model="numpy", forceinline=True)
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


@njit(cache=True, error_model="numpy", forceinline=True)
def fl_segment(r, c):
    """The piece of _fl that holds at ratio r, for the lanes' step loop: (i, lo, hi - lo, start,
    end), on which _fl(r') = lo + (s' - i) (hi - lo) for every s' = (r' - 0.6) * 10 in
    [start, end).  Inside [0.6, 1.4] the piece is a node pair: start = i and end = i + 1, or
    7.999999999 on the last pair, where _fl clamps s.  Outside it is the zero piece below 0.6
    (s < 0) or above 1.4 (s > 8; both bounds are exact in floating point, the rounding of s
    being monotonic).  Selects on float compares only (vectorisable)."""
    s = (r - 0.6) * 10.0
    i = math.floor(min(max(s, 0.0), 7.999999999))
    lo, hi = c[C_FL], c[C_FL + 1]
    for k in range(1, 8):
        on = i == k
        lo = c[C_FL + k] if on else lo
        hi = c[C_FL + k + 1] if on else hi
    if r < 0.6:
        return 0.0, 0.0, 0.0, -math.inf, 0.0
    if r > 1.4:
        return 0.0, 0.0, 0.0, _ABOVE_8, math.inf
    return i, lo, hi - lo, i, min(i + 1.0, 7.999999999)


#: The smallest double above 8: s > 8 exactly when r > 1.4.
_ABOVE_8 = float(np.nextafter(8.0, np.inf))


@njit(cache=True, error_model="numpy", forceinline=True)
def _fl_held(r, seg):
    """_fl on a held piece seg = fl_segment(...) (of an earlier CE length): bit for bit the same
    number as _fl while s stays in [start, end).  Returns (fl, 1.0 if s left that range else
    0.0); the caller redoes such an interval with _fl (:func:`musclepipe.numerics.lanes.run_lanes`)."""
    i, lo, dl, start, end = seg
    s = (r - 0.6) * 10.0
    left = (s < start) | (s >= end)
    return lo + (s - i) * dl, (1.0 if left else 0.0)


@njit(cache=True, error_model="numpy", forceinline=True)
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


@njit(cache=True, error_model="numpy", forceinline=True)
def _rhs(x1, v1, x2, v2, x3, v3, lp, hv, fvh, free, ef, c, has_fl, has_spindle, has_stop, seg):
    """Accelerations and power terms (SPEC §1): CE, PE, damper (and spindle) between Body1 and
    Body2; tendons Ground1-Body1 and Body2-Body3 (or Ground2).  c: :func:`_consts`; seg: ``()``
    (fl by :func:`_fl`) or a held node pair (:func:`_fl_held`).  The last element is 1.0 when
    the held pair did not apply."""
    L = x2 - x1
    Ldot = v2 - v1
    fce = c[C_GAIN] * hv * fvh
    left = 0.0
    if has_fl:
        if len(seg) > 0:
            flv, left = _fl_held(L * c[C_ILO], seg)
            fce *= flv
        else:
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
            -fce * Ldot, ef * dx3, b * Ldot * Ldot, ppole, left)


@njit(cache=True, error_model="numpy", forceinline=True)
def _rk4(x1, v1, x2, v2, x3, v3, lp, hs, e1, e2, q1, q2, fvh, free, ef, c, has_fl, has_spindle,
         has_stop, seg):
    """One RK4 step of length hs for run j; returns the increments of the 11 states and, last,
    whether a stage left the held fl node pair seg (see :func:`_rhs`).  The twitch exponentials
    at the stage times are e * q**(0, 1, 1, 2) with q = exp(-hs/(2 tau))."""
    a1 = c[C_A1]
    a2 = c[C_A2]
    h0 = a1 * e1 - a2 * e2
    hm = a1 * e1 * q1 - a2 * e2 * q2
    h1 = a1 * e1 * q1 * q1 - a2 * e2 * q2 * q2
    hh = 0.5 * hs
    k1 = _rhs(x1, v1, x2, v2, x3, v3, lp, h0, fvh, free, ef, c, has_fl, has_spindle, has_stop, seg)
    k2 = _rhs(x1 + hh * k1[0], v1 + hh * k1[1], x2 + hh * k1[2], v2 + hh * k1[3], x3 + hh * k1[4],
              v3 + hh * k1[5], lp + hh * k1[6], hm, fvh, free, ef, c, has_fl, has_spindle, has_stop, seg)
    k3 = _rhs(x1 + hh * k2[0], v1 + hh * k2[1], x2 + hh * k2[2], v2 + hh * k2[3], x3 + hh * k2[4],
              v3 + hh * k2[5], lp + hh * k2[6], hm, fvh, free, ef, c, has_fl, has_spindle, has_stop, seg)
    k4 = _rhs(x1 + hs * k3[0], v1 + hs * k3[1], x2 + hs * k3[2], v2 + hs * k3[3], x3 + hs * k3[4],
              v3 + hs * k3[5], lp + hs * k3[6], h1, fvh, free, ef, c, has_fl, has_spindle, has_stop, seg)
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
            w * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10]),
            max(max(k1[11], k2[11]), max(k3[11], k4[11])))


@njit(cache=True, error_model="numpy", forceinline=True)
def rk4_step(x1, v1, x2, v2, x3, v3, lp, hs, e1, e2, q1, q2, fvh, free, ef, c, has_fl, has_spindle, has_stop,
             seg=()):
    """:func:`_rk4` typed once per model variant and inlined by LLVM (``forceinline``) into its
    callers: numba's own inlining re-types the four stages in every caller, which made compiling
    several times slower for the same machine code."""
    return _rk4(x1, v1, x2, v2, x3, v3, lp, hs, e1, e2, q1, q2, fvh, free, ef, c, has_fl, has_spindle, has_stop,
                seg)


@njit(cache=True, error_model="numpy", forceinline=True)
def _energy_of(x1, v1, x2, v2, x3, v3, lp, mm, ml, kse, s0, kpe, pe0, kss, ls0, kp, lp0, c, has_spindle, has_stop):
    """Kinetic + elastic energy (J) of one state (shared by both kernels, so they agree bit for bit)."""
    L = x2 - x1
    e = 0.25 * mm * (v1 * v1 + v2 * v2) + 0.5 * ml * v3 * v3
    e += 0.5 * kse * ((x1 - s0) ** 2 + (x3 - x2 - s0) ** 2) + 0.5 * kpe * (L - pe0) ** 2
    if has_spindle:
        ts, _, lpa, _, ls, _ = _spindle(L, v2 - v1, lp, c, has_stop)
        e += ts * ts / (2.0 * c[C_KT2]) + 0.5 * kss * (ls - ls0) ** 2
        e += 0.5 * kp * (lpa - lp0) ** 2
    return e


@njit(cache=True, error_model="numpy")
def _energy(S, j, P, c, has_spindle, has_stop):
    """Kinetic + elastic energy of run j (J)."""
    return _energy_of(S[0, j], S[1, j], S[2, j], S[3, j], S[4, j], S[5, j], S[6, j], P[MM, j], P[ML, j], P[KSE, j],
                      P[SE0, j], P[KPE, j], P[PE0, j], P[KSS, j], P[LS0, j], P[KP, j], P[LP0, j], c, has_spindle,
                      has_stop)


@njit(cache=True, error_model="numpy")
def prologue(P, fly, n_sub_all, n_fine_all, spindle_t, has_stop):
    """Initial states S (NSTATE, R), derived constants D (ND, R), twitch exponentials E (2, R)
    and initial energies e0 (R,) of R runs."""
    has_spindle = len(spindle_t) > 0
    R = P.shape[1]
    S = np.zeros((NSTATE, R))
    D = np.zeros((ND, R))
    E = np.ones((2, R))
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
    return S, D, E, e0


#: Every function compiles with error_model="numpy": a float division by zero gives inf/nan
#: (caught by the divergence check) instead of a Python exception, which removes a branch from
#: every division (1.9x on the step loop of an experimental run-interleaved kernel; within noise
#: for Model 4 here).  Parameters are validated before the kernel runs.
#: Compile-time flags: numba specialises on argument types, and the length of a tuple is part of
#: its type, so ``()`` / ``(1,)`` make a part absent / present in the machine code itself.  The
#: parts evaluated in every RK4 stage (fl, spindle) are such flags, so a model's kernel has no
#: branches for parts it lacks (measured 1.4-1.7x faster than run-time booleans in the stages);
#: fv (evaluated once per sample) and the hard stop (one select in the spindle) are run-time
#: booleans, which leaves four kernels to compile for the nine models.
ON = (1,)
OFF = ()


def flag(value: bool):
    return ON if value else OFF
