"""The compiled hybrid integrator's parts (numba, ``cache=True``): right-hand side, RK4 step,
spindle chain, fl, energy, initial state.  The loop that drives them over the samples of a
batch of runs is :func:`musclepipe.numerics.lanes.run_lanes`; the parts (fl, fv, spindle, reflex,
end condition) are :mod:`musclepipe.numerics.parts`, every index :mod:`musclepipe.numerics.layout`.

What it integrates (docs/spec.md §1-§7): Body1 and Body2 (half the muscle mass each) joined by the CE in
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
spindle's 0.002 g nodes are treated as massless (force balance along the chain, docs/spec.md §6): the
pole length is then a first-order state (algebraic when its damping is 0) and the hard stop of
Model 8 a kink in the chain's force law, both integrated with the same RK4 step.

Work terms (CE, load) and dissipation (PE damper, spindle pole damper) are integrated as extra
states inside the same RK4 steps, so the energy balance is checked to the scheme's accuracy
rather than to that of a quadrature of sampled output.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from musclepipe.numerics.layout import DER, ND, NMECH, NSTATE, PAR, PARAMETERS, Consts, Mech, Rates
from musclepipe.numerics.parts import activation_rate, fl_full, fl_held, spindle
from musclepipe.numerics.statecode import combine, consts_of, initial_mech, lane_consts, stage

__all__ = ["Consts", "Held", "Mech", "Twitch", "consts_of", "energy_of", "lane_consts", "prologue", "rk4_step"]

#: Kernel order of the per-run parameter vector (:data:`musclepipe.numerics.layout.PARAMETERS`).
LAYOUT = PARAMETERS
STATUS_OK, STATUS_DIVERGED = 0, 1

#: An RK4 step's length and the twitch: exponentials e1, e2 at its start, decays q = exp(-hs/(2 tau)).
Twitch = namedtuple("Twitch", ("hs", "e1", "e2", "q1", "q2"))
#: The inputs held over a sample interval: fv, whether Body3 is free, the load ef (N), the
#: excitation u (with the activation part).
Held = namedtuple("Held", ("fvh", "free", "ef", "exc"))


@njit(cache=True, error_model="numpy", forceinline=True)
def _rhs(s, hv, u, c, parts, fl_src):
    """Accelerations and power terms (docs/spec.md §1): CE, PE, damper (and spindle) between Body1 and
    Body2; tendons Ground1-Body1 and Body2-Body3 (or Ground2).  hv: the twitch h(tau) (the CE's
    drive, or with the activation part a * ce_max_force, the state a following the excitation
    u.exc: :func:`musclepipe.numerics.parts.activation_rate`); fl_src:
    a held fl piece (:func:`musclepipe.numerics.parts.fl_held`, 7 numbers) or (W, j, geo) for
    the full lookup from lane j's table (:func:`musclepipe.numerics.parts.fl_full`).  The last element is 1.0 when the held piece did not apply."""
    L = s.x2 - s.x1
    Ldot = s.v2 - s.v1
    dact = 0.0
    if len(parts.activation) > 0:  # the excitation-driven CE in place of the twitch
        fce = c.fmax * s.act * u.fvh
        dact = activation_rate(u.exc, s.act, c)
    else:
        fce = c.gain * hv * u.fvh
    left = 0.0
    if len(parts.fl) > 0:
        if len(fl_src) == 7:
            flv, left = fl_held(L * c.inv_lo, fl_src)
            fce *= flv
        else:
            fce *= fl_full(L * c.inv_lo, fl_src[0], fl_src[1], fl_src[2])  # (W, j, geo)
    b = c.b
    tm = fce + c.kpe * (L - c.pe0) + b * Ldot
    lpd = 0.0
    ppole = 0.0
    if len(parts.spindle) > 0:
        ts, lpd, _, lpv, _, _ = spindle(L, Ldot, s.lp, c, parts.stop)
        tm += ts
        ppole = c.bp * lpv * lpv
    tl = c.kse * (s.x1 - c.se0)
    tr = c.kse * (s.x3 - s.x2 - c.se0)
    im = c.inv_m
    a3 = (u.ef - tr) * c.inv_ml * u.free
    dx3 = s.v3 * u.free
    return Rates(x1=s.v1, v1=(tm - tl) * im, x2=s.v2, v2=(tr - tm) * im, x3=dx3, v3=a3, lp=lpd, act=dact,
                 work_ce=-fce * Ldot, work_load=u.ef * dx3, diss_pe=b * Ldot * Ldot, diss_pole=ppole, left=left)


@njit(cache=True, error_model="numpy", forceinline=True)
def _rk4(s, tw, u, c, parts, fl_src):
    """One RK4 step of length tw.hs; returns the increments of the NSTATE states (STATE order)
    and, last, whether a stage left the held fl piece (see :func:`_rhs`).  The twitch exponentials at the
    stage times are e * q**(0, 1, 1, 2)."""
    a1 = c.a1
    a2 = c.a2
    e1, e2, q1, q2, hs = tw.e1, tw.e2, tw.q1, tw.q2, tw.hs
    h0 = a1 * e1 - a2 * e2
    hm = a1 * e1 * q1 - a2 * e2 * q2
    h1 = a1 * e1 * q1 * q1 - a2 * e2 * q2 * q2
    hh = 0.5 * hs
    k1 = _rhs(s, h0, u, c, parts, fl_src)
    k2 = _rhs(stage(s, hh, k1, parts), hm, u, c, parts, fl_src)
    k3 = _rhs(stage(s, hh, k2, parts), hm, u, c, parts, fl_src)
    k4 = _rhs(stage(s, hs, k3, parts), h1, u, c, parts, fl_src)
    return combine(hs, k1, k2, k3, k4, parts)


@njit(cache=True, error_model="numpy", forceinline=True)
def rk4_step(s, tw, u, c, parts, fl_src):
    """:func:`_rk4` typed once per model variant and inlined by LLVM (``forceinline``) into its
    callers: numba's own inlining re-types the four stages in every caller, which made compiling
    several times slower for the same machine code."""
    return _rk4(s, tw, u, c, parts, fl_src)


@njit(cache=True, error_model="numpy", forceinline=True)
def energy_of(s, c, parts):
    """Kinetic + elastic energy (J) of one state (shared by the prologue and the output, so
    they agree bit for bit)."""
    L = s.x2 - s.x1
    e = 0.25 * c.mm * (s.v1 * s.v1 + s.v2 * s.v2) + 0.5 * c.ml * s.v3 * s.v3
    e += 0.5 * c.kse * ((s.x1 - c.se0) ** 2 + (s.x3 - s.x2 - c.se0) ** 2) + 0.5 * c.kpe * (L - c.pe0) ** 2
    if len(parts.spindle) > 0:
        ts, _, lpa, _, ls, _ = spindle(L, s.v2 - s.v1, s.lp, c, parts.stop)
        e += ts * ts / (2.0 * c.kt2) + 0.5 * c.kss * (ls - c.ls0) ** 2
        e += 0.5 * c.kp * (lpa - c.lp0) ** 2
    return e


@njit(cache=True, error_model="numpy")
def prologue(P, n_sub_all, n_fine_all, parts):
    """Initial states S (NSTATE, R), derived constants D (ND, R), twitch exponentials E (2, R)
    and initial energies e0 (R,) of R runs."""
    R = P.shape[1]
    S = np.zeros((NSTATE, R))
    D = np.zeros((ND, R))
    E = np.ones((2, R))
    e0 = np.zeros(R)
    for j in range(R):
        dt = P[PAR.filter_period, j]
        hs = dt / n_sub_all[j]
        D[DER.inv_m, j] = 2.0 / P[PAR.muscle_mass, j]
        D[DER.inv_ml, j] = 1.0 / P[PAR.load_mass, j]
        D[DER.inv_lo, j] = 1.0 / P[PAR.ce_optimal_length, j]
        D[DER.hs, j] = hs
        D[DER.q1, j] = math.exp(-0.5 * hs / P[PAR.twitch_tau1, j])
        D[DER.q2, j] = math.exp(-0.5 * hs / P[PAR.twitch_tau2, j])
        D[DER.hsf, j] = dt / n_fine_all[j]
        D[DER.q1f, j] = math.exp(-0.5 * D[DER.hsf, j] / P[PAR.twitch_tau1, j])
        D[DER.q2f, j] = math.exp(-0.5 * D[DER.hsf, j] / P[PAR.twitch_tau2, j])
        D[DER.kt2, j] = 0.5 * P[PAR.spindle_tissue_stiffness, j]
        D[DER.csp, j] = 1.0 / D[DER.kt2, j] + 1.0 / P[PAR.spindle_se_stiffness, j]
        D[DER.inv_tact, j] = 1.0 / P[PAR.activation_time_constant, j]
        D[DER.inv_tdeact, j] = 1.0 / P[PAR.deactivation_time_constant, j]
        s = initial_mech(P, j)
        for i in range(NMECH):
            S[i, j] = s[i]
        e0[j] = energy_of(s, consts_of(P, D, j), parts)
    return S, D, E, e0


#: Every function compiles with error_model="numpy": a float division by zero gives inf/nan
#: (caught by the divergence check) instead of a Python exception, which removes a branch from
#: every division.  Parameters are validated before the kernel runs.
#: Compile-time flags: numba specialises on argument types, and the length of a tuple is part of
#: its type, so ``()`` / ``(1,)`` make a part absent / present in the machine code itself.  The
#: parts evaluated in every RK4 stage (fl, spindle) are such flags, so a model's kernel has no
#: branches for parts it lacks (faster than run-time booleans in the stages);
#: fv (evaluated once per sample) and the hard stop (one select in the spindle) are run-time
#: booleans, which leaves four kernels to compile for the nine models.
ON = (1,)
OFF = ()


def flag(value: bool):
    return ON if value else OFF
