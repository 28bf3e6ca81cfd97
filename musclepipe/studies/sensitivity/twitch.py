"""Where a study's box leaves the twitch of eq. 4.1: the per-period mean twitch, checked before
anything runs.

The CE force is the gain times h(t - t_last) (docs/spec.md §2), the twitch
h(tau) = a1 e^(-tau/tau1) - a2 e^(-tau/tau2) restarted at every stimulus.  Over one stimulus
period T = 1/f its mean is

    m(T) = (a1 tau1 (1 - e^(-T/tau1)) - a2 tau2 (1 - e^(-T/tau2))) / T     (grams)

a small difference of two near-equal terms (thesis values, 20 Hz: 1230.9 - 1200.5 = 30.4 g s
over T = 0.05 s, a mean of 607 g).  Where m <= 0 the CE pushes on average over a period: the muscle model no longer
describes a contraction (the saturation point is <= 0, there is no build-up time).  A study whose
box varies tau1, tau2, a1 or a2 apart can reach that region; :func:`no_pull_fraction` says how
much of the design lies there, per stimulus frequency, so the command warns before it runs.
The factors ``twitch_time_scale`` and ``twitch_amplitude_scale`` (:data:`musclepipe.model.
parameters.TWITCH_SCALES`) vary the twitch as a whole: the amplitude factor never changes m's
sign, and with the thesis's constants m > 0 at every time factor s (s m(T) is the integral of h over
T / s of its own time, which rises while h > 0 and falls after its zero crossing at 38.7 ms only
towards a1 tau1 - a2 tau2 = 10.8 g s > 0).

The frequency is the base stimulus frequency; Models 7-8 change it by the reflex (§4.3.2.7).
"""

from __future__ import annotations

import math

import numpy as np

from musclepipe.errors import InputError
from musclepipe.model.parameters import BY_NAME, TWITCH_SCALES

TWITCH = ("twitch_a1", "twitch_tau1", "twitch_a2", "twitch_tau2")


def twitch_constants(names, x: np.ndarray) -> dict[str, np.ndarray]:
    """a1, tau1, a2, tau2 (g, s) at each design point (rows of x, columns ``names``), the twitch
    factors folded in as :func:`musclepipe.model.parameters.resolve` does; the thesis's value where
    the design does not vary a constant."""
    x = np.asarray(x, dtype=float)
    col = {n: i for i, n in enumerate(names)}

    def value(n):
        return x[:, col[n]] if n in col else np.full(len(x), BY_NAME[n].value)

    out = {n: value(n) for n in TWITCH}
    for factor, targets in TWITCH_SCALES.items():
        s = value(factor)
        for n in targets:
            out[n] = out[n] * s
    return out


def mean_twitch(c: dict[str, np.ndarray], frequency: float) -> np.ndarray:
    """The per-period mean of h over T = 1/frequency (grams), at each point of ``c``."""
    period = 1.0 / float(frequency)
    a1, t1, a2, t2 = (c[n] for n in TWITCH)
    return (a1 * t1 * -np.expm1(-period / t1) - a2 * t2 * -np.expm1(-period / t2)) / period


def no_pull_fraction(names, x: np.ndarray, frequency: float) -> float:
    """Fraction of the design's points whose per-period mean twitch at ``frequency`` is <= 0."""
    if len(x) == 0 or not set(names) & (set(TWITCH) | set(TWITCH_SCALES)):
        return 0.0
    return float(np.mean(mean_twitch(twitch_constants(names, x), frequency) <= 0))


def warnings_for(names, x: np.ndarray, frequencies) -> list[str]:
    """One line per stimulus frequency where some of the design has a mean twitch <= 0."""
    lines = []
    for f in frequencies:
        frac = no_pull_fraction(names, x, f)
        if frac > 0:
            lines.append(f"warning: at {f} Hz the per-period mean twitch (eq. 4.1) is <= 0 at {frac:.1%} of the "
                         f"design's points: there the CE pushes on average, the saturation point is <= 0 and the "
                         f"build-up time does not exist, so the indices describe the arithmetic of eq. 4.1 rather "
                         f"than a contraction; vary twitch_time_scale and twitch_amplitude_scale (the twitch as "
                         f"a whole) instead of its four constants apart")
    return lines


# --------------------------------------------------------------------------- the physiologist's terms

def _h(c: dict[str, float], t: float) -> float:
    return c["twitch_a1"] * math.exp(-t / c["twitch_tau1"]) - c["twitch_a2"] * math.exp(-t / c["twitch_tau2"])


def describe(constants: dict[str, float] | None = None) -> dict[str, float]:
    """The twitch of eq. 4.1 as a physiologist describes one: its peak (g), time to peak and
    half-relaxation time (s, from the peak until h falls to half of it), and the time it crosses
    0 (s; after it the twitch pushes).  ``constants``: a1, tau1, a2, tau2 (default: a resolved
    set's, the thesis's).

    With the thesis's constants the twitch has no rise: h'(0) = a2/tau2 - a1/tau1 < 0, so it
    peaks at t = 0 at a1 - a2 = 2,299 g and falls from there; a time to peak other than 0 is not
    a shape eq. 4.1 takes with these constants (the factors keep it at 0)."""
    from scipy.optimize import brentq

    from musclepipe.model.parameters import resolve

    c = {n: float(v) for n, v in (constants or resolve()).items() if n in TWITCH}
    a1, t1, a2, t2 = (c[n] for n in TWITCH)
    slope0 = a2 / t2 - a1 / t1
    t_peak = 0.0
    if slope0 > 0 and t1 != t2:  # a rise: the peak where h' = 0
        t_peak = math.log(a1 * t2 / (a2 * t1)) / (1 / t1 - 1 / t2)
    peak = _h(c, t_peak)
    if peak <= 0:
        raise InputError(f"the twitch never pulls (its largest value is {peak:g} g)")
    span = 50 * max(t1, t2)
    ends = [t_peak, span]
    if _h(c, span) < 0:  # it crosses 0 before the span ends
        zero = brentq(lambda t: _h(c, t), t_peak, span, xtol=1e-15, rtol=1e-14)
        ends = [t_peak, zero]
    else:
        zero = math.inf
    half = brentq(lambda t: _h(c, t) - peak / 2, *ends, xtol=1e-15, rtol=1e-14)
    return {"peak_g": peak, "time_to_peak_s": t_peak, "half_relaxation_s": half - t_peak, "zero_crossing_s": zero}


def factors_from(peak_g: float, half_relaxation_s: float, time_to_peak_s: float = 0.0) -> dict[str, float]:
    """The factors (``twitch_time_scale``, ``twitch_amplitude_scale``) that give the thesis's
    twitch this peak (g) and half-relaxation time (s): the factors scale the peak and every time
    of the twitch (k h(t / s)), so each is a ratio to the thesis's :func:`describe`.  A time to peak
    other than the thesis's (0) is refused: the factors cannot give it."""
    base = describe()
    if time_to_peak_s != base["time_to_peak_s"]:
        raise InputError(f"time to peak {time_to_peak_s:g} s: the twitch of eq. 4.1 with the thesis's constants "
                         f"peaks at t = 0 and the factors keep it there")
    for label, v in (("peak", peak_g), ("half-relaxation time", half_relaxation_s)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(f"{label} {v!r} must be a positive number")
    return {"twitch_time_scale": half_relaxation_s / base["half_relaxation_s"],
            "twitch_amplitude_scale": peak_g / base["peak_g"]}
