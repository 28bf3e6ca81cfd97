"""What ``identify`` will simulate, bounded before any work (docs/limits.md).

The fit simulates Model 9 (§4.3.9) at every trial's protocol, for as long as the longest trial
lasts, at the RK4 substeps the prior's stiffest corner needs (:func:`~musclepipe.numerics.steps.auto_substeps`),
once per unknown and trial in each Jacobian, and runs its starts side by side.  Nothing else
bounds that: two 1000-s trials held 8.8 GB within a minute, and a prior that allows
``se_stiffness`` 1e12 asks for 1001 substeps a sample.  So three limits are checked when the
trials and the prior are known, before the first simulation, each refused in one line that
names the limit and how to raise it:

* **trial length**: at most :data:`MAX_TRIAL_S` simulated seconds (``MUSCLEPIPE_IDENTIFY_MAX_TRIAL_S``);
  quick-release trials last about a second (§4.3.9).
* **memory**: the frames of one Jacobian (every unknown and trial; time and two columns) and the
  Jacobian itself, times the starts that run at once, within the memory budget
  (``MUSCLEPIPE_MEMORY_BUDGET``, :func:`musclepipe.numerics.limits.memory_budget`).
* **work**: at most :data:`MAX_STEPS` RK4 lane-steps in one Jacobian (runs x samples x
  substeps, ``MUSCLEPIPE_IDENTIFY_MAX_STEPS``): the fit makes a few hundred simulations of about
  that size.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from musclepipe.errors import InputError
from musclepipe.numerics import limits

#: simulated seconds a trial may ask for; a quick release is recorded for about a second
MAX_TRIAL_S = 10.0
TRIAL_ENV = "MUSCLEPIPE_IDENTIFY_MAX_TRIAL_S"
#: RK4 lane-steps of one Jacobian, at most: 38 times the designed protocol's, 18 times the
#: thesis protocol's (configs/identify-protocol.toml, 7 trials of 2 s; default prior;
#: ``python benchmarks/limits_identify_plan.py``).  A fit makes ~240 simulate_batch calls of about
#: that size (docs/identify.md, Speed), at ~40 ns a lane-step: this bounds it to ~15 CPU-minutes.
MAX_STEPS = 1e8
STEPS_ENV = "MUSCLEPIPE_IDENTIFY_MAX_STEPS"
#: the Jacobian is held about three times (least_squares' copy, the stacked prior rows, the SVD)
JACOBIAN_COPIES = 3


def _limit(env: str, default: float) -> float:
    raw = os.environ.get(env)
    if raw is None or not raw.strip():
        return default
    try:
        value = float(raw)
    except ValueError:
        raise InputError(f"{env}={raw!r} is not a number") from None
    if not value > 0:
        raise InputError(f"{env}={raw!r} must be > 0")
    return value


@dataclass(frozen=True)
class Plan:
    """The largest simulation the fit makes: one Jacobian (a run per unknown and trial, and the
    base point's)."""

    duration_s: float
    samples: int  # of each run, at the simulation's 1e-4 s
    substeps: int
    columns: int  # of the Jacobian: the unknowns, and the base point
    trials: int
    parallel: int  # starts at once
    data_samples: int  # all trials' samples

    @property
    def runs(self) -> int:
        return self.columns * self.trials

    @property
    def steps(self) -> float:
        return float(self.runs) * self.samples * self.substeps

    @property
    def bytes(self) -> float:
        frames = self.runs * 3 * self.samples * 8.0  # time, total length, tendon force
        jacobian = 2.0 * self.data_samples * self.columns * 8.0 * JACOBIAN_COPIES  # length and force rows
        return self.parallel * (frames + jacobian)


def plan(trials, prior, starts: int) -> Plan:
    """The size of the fit's largest simulation (no simulation is run)."""
    from musclepipe.model.parameters import resolve
    from musclepipe.studies.identify.forward import Forward

    fw = Forward(list(trials), prior, (1.0, 1.0))  # the noise levels do not change the size
    dt = float(resolve(prior.base_overrides())["filter_period"])  # the simulation's sample interval
    return Plan(fw.duration, int(fw.duration / dt) + 1, int(fw.substeps), len(fw.x0) + 1, len(fw.trials),
                min(max(1, starts), os.cpu_count() or 1), sum(int(t.time_s.size) for t in fw.trials))


def check(trials, prior=None, starts: int = 2) -> Plan:
    """Refuse (InputError, one line) trials and a prior whose fit exceeds a limit (module doc)."""
    from musclepipe.studies.identify.prior import default_prior

    trials = list(trials)
    prior = default_prior() if prior is None else prior
    max_s = _limit(TRIAL_ENV, MAX_TRIAL_S)
    for t in trials:
        span = float(t.time_s[-1]) - min(0.0, float(t.time_s[0]))
        if span > max_s:
            raise InputError(f"trial {t.name!r} lasts {span:.4g} s; identify simulates at most {max_s:g} s a trial "
                             f"(a quick release lasts about a second); set {TRIAL_ENV} to raise the limit")
    p = plan(trials, prior, starts)
    max_steps = _limit(STEPS_ENV, MAX_STEPS)
    if p.steps > max_steps:
        raise InputError(f"the fit's Jacobian is {p.steps:.3g} RK4 lane-steps ({p.runs} runs of {p.samples:,} samples "
                         f"at {p.substeps} RK4 substeps a sample, what the prior's stiffest corner needs); the limit is "
                         f"{max_steps:.3g}: narrow the prior's bounds or shorten the trials, or set {STEPS_ENV}")
    budget = limits.memory_budget()
    if p.bytes > budget:
        raise InputError(f"the fit needs {limits.human(p.bytes)} ({p.parallel} starts at once, each {p.runs} runs of "
                         f"{p.samples:,} samples and its Jacobian); the budget is {limits.human(budget)} "
                         f"({limits.BUDGET_ENV} or {limits.BUDGET_FRACTION:.0%} of available memory): shorten the "
                         f"trials, use fewer --starts or set {limits.BUDGET_ENV}")
    return p
