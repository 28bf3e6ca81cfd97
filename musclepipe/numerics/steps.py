"""RK4 step sizes: how many steps per sample interval a run's parameters need
(:func:`auto_substeps`, the fastest mode's stability bound), the user's ``substeps`` checked
against :data:`musclepipe.numerics.limits.MAX_SUBSTEPS`, and the finer steps right after each
stimulus (:func:`fine_window`).  Plain Python on a run's resolved parameters: the kernel gets
the numbers, not these functions (docs/numerics.md)."""

from __future__ import annotations

import math
from typing import Mapping

from musclepipe.errors import InputError
from musclepipe.model.validate import check_real
from musclepipe.numerics import limits


def check_substeps(substeps: object) -> int | None:
    if substeps is None:
        return None
    return int(check_real("substeps", substeps, "RK4 steps per sample interval", positive=True, integer=True,
                          maximum=limits.MAX_SUBSTEPS, why_max="shorter steps add only round-off"))


def auto_substeps(p: Mapping[str, float]) -> int:
    """RK4 steps per sample interval so that |h * lambda| <= 1 for the fastest mode.

    Rates (1/s): the PE damper on the Body1-Body2 relative mode (reduced mass M/4), the
    tendon/PE oscillation of one body, Body3 on its tendon, the spindle pole (free and in
    contact with the Model 8 stop) and, with an excitation, the activation (1 / tau(u) lies
    between 1 / tau_act and 1 / tau_deact).  Thesis defaults give one step (h * lambda = 0.98).
    """
    M, k = p["muscle_mass"], p["se_stiffness"]
    kspin = 0.5 * p["spindle_tissue_stiffness"]
    rates = [
        4.0 * p["pe_damping"] / M,
        math.sqrt(2.0 * (k + 2.0 * p["pe_stiffness"]) / M),
        math.sqrt(k / p["load_mass"]),
    ]
    if p["spindle_pe_damping"] > 0:
        rates.append((p["spindle_pe_stiffness"] + kspin) / p["spindle_pe_damping"])
    if "activation_time_constant" in p:  # a run with an excitation: da/dt has rates 1/tau_act .. 1/tau_deact
        rates.append(1.0 / min(p["activation_time_constant"], p["deactivation_time_constant"]))
    n = p["filter_period"] * max(rates) / 1.0 - 1e-12
    if not n <= limits.MAX_SUBSTEPS:  # also NaN/inf from extreme overrides
        raise InputError(f"these parameters need {n:.3g} RK4 steps per sample interval (the fastest mode, "
                         f"auto_substeps), more than the maximum {limits.MAX_SUBSTEPS}: a heavier mass, a smaller "
                         "stiffness or damping, or a shorter filter_period")
    return max(1, math.ceil(n))


#: RK4 steps are FINE_FACTOR times shorter right after each stimulus, for FINE_WINDOW_TAUS time
#: constants of the fast mode (see :func:`fine_window`).
FINE_FACTOR = 4
FINE_WINDOW_TAUS = 5.0


def fine_window(p: Mapping[str, float]) -> int:
    """Sample intervals after each stimulus that get FINE_FACTOR x shorter RK4 steps.

    The CE force jumps by ~23 N at every stimulus and excites the Body1-Body2 damper mode
    (time constant M / (4 b) = 1e-4 s with thesis values).  Resolving its first five time
    constants finely keeps saturation and ending points as close to the refined limit as ten
    did (worst 3.3e-6 over 13 cases, `python benchmarks/fine_window.py`; 1.2e-5 with three,
    3.4e-4 with none) and takes 1.18 RK4 steps per interval at 100 Hz instead of 1.33.
    """
    if p["pe_damping"] <= 0:
        return 1
    tau_fast = p["muscle_mass"] / (4.0 * p["pe_damping"])
    # at most 2**62: a count of sample intervals (a longer window than the run is the whole run)
    return max(1, math.ceil(min(FINE_WINDOW_TAUS * tau_fast / p["filter_period"], 2.0**62)))
