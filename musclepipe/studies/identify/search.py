"""The design search: the quick-release protocol (clamp settings, loads, release
time, record lengths) that the identify fit's Fisher information at the nominal muscle says pins
fv/fv(0) best over a target velocity range, within what an experimenter can run.

What is searched (a stated, finite budget; :class:`Budget`):

- **clamp settings**: ``clamps_mm``, the CE's initial length (``ce_initial_length``: the
  clamp holds the total length at this + 2 SE rest lengths), up to 57.5 mm.  In this model a
  clamp above ~60.2 mm leaves the CE at rest beyond fl's support (fl = 0 past 1.4 Lo, §4.3.2.3)
  and it never builds force; at 60 mm the CE sits at Lo during the hold, the edge of that cliff,
  which a hidden muscle with a stiffer tendon may cross.  The CE's length during the hold
  (mid-ripple, nominal muscle) is reported and must lie inside ``ce_bounds``;
- **loads**: ``load_fractions`` of the isometric force measured in the trial's own hold, from
  assisting (< 0) to above-isometric (> 1, lengthening);
- **release time**: ``release_times``, each at ``phases`` of the stimulus period (the release
  can fall anywhere in the twitch sawtooth, §4.3.1);
- **record length**: each trial is recorded for ``post_max_s`` after the release, or less: it
  ends 1 ms before the first of the design muscles' CEs would leave ``ce_bounds`` x Lo (a rig's
  stroke stop, so the muscle is not driven outside the fl table); a trial with less than
  ``post_min_s`` left is not a candidate;
- **the trial set**: ``trials`` trials (the thesis's seven by default: the same effort), drawn
  with repeats from the candidates of one release time by greedy forward selection, then
  exchange passes (each trial in turn swapped for the candidate that lowers the criterion most,
  until none does; Fedorov's exchange), the per-trial information matrices summed
  (:class:`~musclepipe.studies.identify.design.Information`), so the selection needs no new
  simulation.

**Criterion** (lower is better), averaged over the design muscles: over the target nodes (those
whose interpolation interval meets ``target_cm_s``, v = 0 aside) the sum (``criterion="sum"``,
default: the mean log width, every node counts) or the max (``"max"``: the worst node) of
log10 of the 95 % half-width of fv/fv(0), a node counted at the prior's half-width (no
information) unless the selected trials' filtered velocity reaches ``(1 + margin)`` x its
velocity, or x the target's edge for a node beyond it (fv at 20 cm/s lies between the nodes
16.5 and 22: reaching 21 pins it).  **Design muscles**: the nominal (thesis) muscle and
``muscles - 1`` plausible others drawn as the hidden muscles of the tests are
(:func:`~musclepipe.studies.identify.synthetic.hidden_muscle`, from ``seed``, streams disjoint
from the checks' seeds): a design tuned to the nominal muscle alone reaches its target
velocities by a hair, and misses them on a muscle whose eccentric plateau or tendon differs (a
design is only as good as the nominal guess).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from musclepipe.errors import InputError
from musclepipe.model.parameters import resolve
from musclepipe.numerics.quantities import ending_point
from musclepipe.studies.identify.design import PRIOR_HALF_WIDTH, Information, Widths, information, nominal_muscle
from musclepipe.studies.identify.protocol import Protocol, TrialDesign, thesis_protocol
from musclepipe.studies.identify.synthetic import Muscle, hidden_muscle, isometric_force, protocol_frames, run_protocol

CRITERIA = ("sum", "max")


@dataclass(frozen=True)
class Budget:
    clamps_mm: tuple[float, ...] = (35.0, 40.0, 45.0, 50.0, 55.0, 57.5)
    load_fractions: tuple[float, ...] = tuple(float(q) for q in np.round(np.arange(-1.5, 2.51, 0.25), 3))
    release_times: tuple[float, ...] = (0.75, 1.0)
    phases: tuple[float, ...] = (0.0, 0.5)
    ce_bounds: tuple[float, float] = (0.6, 1.4)
    post_max_s: float = 0.2
    post_min_s: float = 0.02
    trials: int = 7
    target_cm_s: tuple[float, float] = (-20.0, 20.0)
    margin: float = 0.05
    criterion: str = "sum"
    muscles: int = 4  # the nominal one and muscles - 1 plausible others (module doc)
    seed: int = 0

    def check(self) -> None:
        if self.criterion not in CRITERIA:
            raise InputError(f"criterion {self.criterion!r} is not one of {', '.join(CRITERIA)}")
        if self.muscles < 1:
            raise InputError(f"--muscles {self.muscles} must be >= 1 (the nominal muscle)")
        if self.trials < 2:
            raise InputError(f"--trials {self.trials} must be >= 2 (identify needs two trials)")
        if not (0.6 <= self.ce_bounds[0] < self.ce_bounds[1] <= 1.4):
            raise InputError(f"CE bounds {self.ce_bounds} must lie inside the fl table's support 0.6..1.4 Lo")
        if not all(20.0 <= c <= 60.0 for c in self.clamps_mm):
            raise InputError(f"clamp settings {self.clamps_mm} mm must lie in 20..60 mm (beyond ~60.2 mm the CE "
                             "never builds force)")
        if not self.target_cm_s[0] < 0 < self.target_cm_s[1]:
            raise InputError(f"target velocities {self.target_cm_s} must span 0 (cm/s)")
        if not all(0.3 <= r <= 1.5 for r in self.release_times):
            raise InputError(f"release times {self.release_times} must lie in 0.3..1.5 s (the hold must reach "
                             "its steady state, ~0.3 s at 100 Hz)")


@dataclass
class Design:
    chosen: Widths
    thesis: Widths
    score: float
    thesis_score: float
    by_release: list[tuple[float, float]]  # (release time, best score there)
    candidates: int
    seconds: float
    budget: Budget
    fiso_by_hold: dict[float, float] = field(default_factory=dict)  # nominal isometric force per clamp (N)
    hold_ratio_by_ce: dict[float, float] = field(default_factory=dict)  # nominal CE during the hold, in Lo
    chosen_by_muscle: list[Widths] = field(default_factory=list)  # [nominal, the design's other muscles]
    thesis_by_muscle: list[Widths] = field(default_factory=list)


def target_nodes(nodes: np.ndarray, target: tuple[float, float]) -> np.ndarray:
    """Nodes whose interpolation interval (x[j-1], x[j+1]) meets the target range, v = 0 aside."""
    n = nodes.size
    lo = np.array([-np.inf if j == 0 else nodes[j - 1] for j in range(n)])
    hi = np.array([np.inf if j == n - 1 else nodes[j + 1] for j in range(n)])
    return (hi > target[0]) & (lo < target[1]) & (nodes != 0.0)


def score(w: Widths, budget: Budget) -> float:
    """The criterion of the module doc (lower is better)."""
    v = w.nodes
    lo, hi = budget.target_cm_s
    need = np.clip(v, lo, hi) * (1 + budget.margin)  # a node past the target's edge: the edge
    reached = (need >= w.vf_range[0]) & (need <= w.vf_range[1])
    t = target_nodes(v, budget.target_cm_s)
    h = np.log10(np.where(reached, np.minimum(w.half_width, PRIOR_HALF_WIDTH), PRIOR_HALF_WIDTH)[t])
    return float(h.max() if budget.criterion == "max" else h.sum())


def select(infos: list[Information], budget: Budget) -> tuple[list[int], float]:
    """Greedy forward selection of ``budget.trials`` candidates (repeats allowed), then exchange
    passes until no swap lowers the criterion averaged over the design muscles (module doc)."""
    n = len(infos[0].matrices)

    def f(sel):
        return float(np.mean([score(info.widths(sel), budget) for info in infos]))

    sel: list[int] = []
    for _ in range(budget.trials):
        sel.append(min(range(n), key=lambda c: f(sel + [c])))
    best = f(sel)
    for _ in range(20):  # passes; each strictly lowers the criterion or stops
        improved = False
        for k in range(len(sel)):
            for c in range(n):
                trial = sel[:k] + [c] + sel[k + 1:]
                s = f(trial)
                if s < best - 1e-9:
                    sel, best, improved = trial, s, True
        if not improved:
            break
    return sorted(sel), best


def hold_ratio(muscle: Muscle, ce_initial_m: float, release_s: float = 1.0) -> float:
    """The CE's length during the hold (mid-ripple, Table 5.2's ending point), in Lo."""
    frame = run_protocol(muscle, [0.0], ce_initial_m, release_s, release_s + 0.01, ("ce_length_mm",), refine=1)[0]
    return ending_point(frame) * 1e-3 / resolve()["ce_optimal_length"]


def candidates(muscles: list[Muscle], clamps, release_s: float, budget: Budget) -> Protocol:
    """Every (clamp, load) of the budget, each recorded until the first of the design muscles'
    CEs leaves the bounds, or ``post_max_s`` (module doc); those with less than ``post_min_s``
    left are dropped."""
    lo_mm = resolve()["ce_optimal_length"] * 1e3
    full = Protocol("candidates", tuple(TrialDesign(q, ce, budget.post_max_s) for ce in clamps
                                        for q in budget.load_fractions), release_s, muscles[0].frequency)
    post = np.full(len(full.trials), budget.post_max_s)
    for m in muscles:
        for j, fr in enumerate(protocol_frames(m, full, refine=1, columns=("ce_length_mm",))):
            after = fr[fr["time_s"] >= release_s]
            ce = after["ce_length_mm"].to_numpy()
            out = (ce < budget.ce_bounds[0] * lo_mm) | (ce > budget.ce_bounds[1] * lo_mm)
            if out.any():  # the record ends a whole ms before the CE gets there
                exit_s = float(after["time_s"].to_numpy()[np.argmax(out)]) - release_s
                post[j] = min(post[j], np.floor(exit_s * 1e3 - 1) / 1e3)
    keep = [TrialDesign(t.load_fraction, t.ce_initial_m, round(float(p), 3))
            for t, p in zip(full.trials, post) if p >= budget.post_min_s]
    return Protocol("designed", tuple(keep), release_s, muscles[0].frequency)


def design_muscles(budget: Budget, nominal: Muscle) -> list[Muscle]:
    """The nominal muscle and ``budget.muscles - 1`` plausible others
    (:func:`~musclepipe.studies.identify.synthetic.hidden_muscle` from ``budget.seed``)."""
    rng = np.random.default_rng(budget.seed)
    return [nominal] + [hidden_muscle(rng, nominal.frequency) for _ in range(budget.muscles - 1)]


def search(budget: Budget = Budget(), muscle: Muscle | None = None, noise: tuple[float, float] | None = None,
           progress=None) -> Design:
    """The search of the module doc; ``progress(line)`` is told each release time's best."""
    budget.check()
    t0 = time.perf_counter()
    muscle = nominal_muscle() if muscle is None else muscle
    muscles = design_muscles(budget, muscle)
    clamps = {}
    for c in budget.clamps_mm:
        ratio = hold_ratio(muscle, c * 1e-3)
        if not budget.ce_bounds[0] <= ratio <= budget.ce_bounds[1]:
            raise InputError(f"clamp {c:g} mm holds the CE at {ratio:.3g} Lo, outside the CE bounds {budget.ce_bounds}")
        clamps[round(c * 1e-3, 9)] = ratio
    period = 1.0 / muscle.frequency
    best = None
    by_release, n_cand = [], 0
    for r0 in budget.release_times:
        for ph in budget.phases:
            r = round(r0 + ph * period, 6)
            pool = candidates(muscles, clamps, r, budget)
            n_cand += len(pool.trials)
            infos = [information(pool, m, noise=noise) for m in muscles]
            sel, s = select(infos, budget)
            by_release.append((r, s))
            if progress:
                progress(f"release at {r:g} s: {len(pool.trials)} candidates, criterion {s:.4g}")
            if best is None or s < best[0] - 1e-9:
                best = (s, [info.widths(sel, "identify-protocol") for info in infos])
    tp = thesis_protocol(muscle.frequency)
    thesis = [information(tp, m, noise=noise).widths(range(len(tp.trials))) for m in muscles]
    chosen = best[1][0].protocol
    fiso = {ce: isometric_force(muscle, ce, chosen.release_s) for ce in chosen.holds}
    return Design(best[1][0], thesis[0], best[0], float(np.mean([score(w, budget) for w in thesis])), by_release,
                  n_cand, time.perf_counter() - t0, budget, fiso, {ce: clamps[ce] for ce in chosen.holds},
                  best[1], thesis)
