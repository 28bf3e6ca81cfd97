"""Where a study's box leaves the twitch of eq. 4.1: the per-period mean twitch, checked before
anything runs.

The CE force is the gain times h(t - t_last) (SPEC §2), the twitch
h(tau) = a1 e^(-tau/tau1) - a2 e^(-tau/tau2) restarted at every stimulus.  Over one stimulus
period T = 1/f its mean is

    m(T) = (a1 tau1 (1 - e^(-T/tau1)) - a2 tau2 (1 - e^(-T/tau2))) / T     (grams)

a small difference of two near-equal terms (thesis values, 20 Hz: 1231 - 1200 = 31 g s over
T = 0.05 s).  Where m <= 0 the CE pushes on average over a period: the muscle model no longer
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

import numpy as np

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
