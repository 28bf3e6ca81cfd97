"""How well a quick-release protocol pins fv, before anyone runs it: the Fisher information of the
output-error fit (:mod:`musclepipe.studies.identify.fit`) at a nominal muscle.

For a protocol (:mod:`.protocol`: clamp settings, loads, release time, record lengths) the nominal
muscle's trials are simulated noise-free, the whitened Jacobian J of the fit is taken at the truth
(one ``simulate_batch`` call per clamp setting), and the 95 % half-widths of fv/fv(0) at the
nodes follow from (J^T J + prior)^-1, with the fit's weak prior on the fv unknowns.  The trials
are independent, so J^T J is a sum of one matrix per trial (:class:`Information`): the design
search (:mod:`.search`) adds and removes trials without simulating again.  Nodes outside the
filtered velocities the chosen trials explore are reported but would not be claimed identified.

The thesis's nominal muscle is the default; a design is only as good as the nominal guess, so it
is checked on hidden muscles (``benchmarks/identify_coverage.py --protocol designed``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from musclepipe.model.parameters import resolve
from musclepipe.model.relations import THESIS_RELATIONS
from musclepipe.studies.identify.fit import Z95
from musclepipe.studies.identify.forward import PRIOR_SD, Forward
from musclepipe.studies.identify.prior import Prior, default_prior
from musclepipe.studies.identify.protocol import Protocol
from musclepipe.studies.identify.synthetic import Muscle, isometric_force, protocol_frames
from musclepipe.studies.identify.trials import measured

#: A node the data do not reach keeps the prior's 95 % half-width (no information).
PRIOR_HALF_WIDTH = Z95 * PRIOR_SD


def nominal_muscle(frequency: int = 100) -> Muscle:
    """The thesis's muscle (§4.3.1, §4.3.2.2): the design's nominal guess."""
    x, y = THESIS_RELATIONS.fv[frequency]
    fv0 = float(THESIS_RELATIONS.fv_factor(frequency, 0.0))
    p = resolve()
    return Muscle(frequency, tuple(x), tuple(v / fv0 for v in y), fv0,
                  {k: p[k] for k in ("se_stiffness", "pe_damping", "pe_stiffness", "muscle_mass", "load_mass")})


def default_noise(muscle: Muscle) -> tuple[float, float]:
    """1 um and 1 % of the isometric force at the thesis's clamp (one transducer, any protocol)."""
    return 1e-3, 0.01 * isometric_force(muscle)


@dataclass(frozen=True)
class Widths:
    protocol: Protocol
    nodes: np.ndarray
    half_width: np.ndarray  # 95 %, in fv(0); PRIOR_HALF_WIDTH where the data say nothing
    vf_range: tuple[float, float]

    @property
    def explored(self) -> np.ndarray:
        return (self.nodes >= self.vf_range[0]) & (self.nodes <= self.vf_range[1])


@dataclass
class Information:
    """Per trial of ``protocol``: its Fisher information at the truth (J_t^T J_t, whitened) and the
    filtered CE velocities it explores; plus the fit's prior rows and the fv layout."""

    protocol: Protocol
    matrices: list[np.ndarray]
    vf_ranges: list[tuple[float, float]]
    prior_matrix: np.ndarray
    nodes: np.ndarray
    free: np.ndarray  # node indices of the fv unknowns
    n_fv: int

    def widths(self, selection, name: str | None = None) -> Widths:
        """The half-widths of a multiset of this protocol's trials (indices; repeats allowed)."""
        sel = list(selection)
        info = self.prior_matrix + sum((self.matrices[i] for i in sel), np.zeros_like(self.prior_matrix))
        hw = np.full(self.nodes.size, PRIOR_HALF_WIDTH)
        try:
            cov = np.linalg.inv(info)
            hw[self.free] = Z95 * np.sqrt(np.maximum(np.diag(cov)[:self.n_fv], 0.0))
        except np.linalg.LinAlgError:
            pass
        hw[self.nodes == 0.0] = 0.0  # fv/fv(0) = 1 there by definition
        lo = min(self.vf_ranges[i][0] for i in sel) if sel else np.inf
        hi = max(self.vf_ranges[i][1] for i in sel) if sel else -np.inf
        trials = tuple(self.protocol.trials[i] for i in sel)
        p = Protocol(name or self.protocol.name, trials, self.protocol.release_s, self.protocol.frequency)
        return Widths(p, self.nodes, hw, (lo, hi))


def truth_vector(fw: Forward, muscle: Muscle) -> np.ndarray:
    """The fit's unknowns at ``muscle`` (fv/fv(0) at the free nodes, force scale, parameters)."""
    return np.concatenate([np.array(muscle.ratios)[fw.form.free], [muscle.fv0 / fw.fv0],
                           [muscle.parameters[p.name] / p.nominal for p in fw.free]])


def information(protocol: Protocol, muscle: Muscle | None = None, prior: Prior | None = None,
                noise: tuple[float, float] | None = None, rate_hz: float = 1000.0, refine: int = 1) -> Information:
    """Every trial's Fisher information at ``muscle`` (default: the nominal one); noise (length mm,
    force N) default :func:`default_noise`.  The data are noise-free and only set the time stamps
    and the clamp lengths (J does not depend on them), so they are integrated at ``refine`` x the
    simulator's own step count (1: the cheapest)."""
    muscle = nominal_muscle(protocol.frequency) if muscle is None else muscle
    prior = default_prior() if prior is None else prior
    noise = default_noise(muscle) if noise is None else noise
    frames = protocol_frames(muscle, protocol, refine)
    trials = [measured(fr, f"trial{j}", None, rate_hz) for j, fr in enumerate(frames)]
    matrices: list = [None] * len(trials)
    ranges: list = [None] * len(trials)
    fw = None
    for hold in protocol.holds:  # one batch per clamp setting keeps a batch's memory bounded
        idx = [i for i, t in enumerate(protocol.trials) if t.ce_initial_m == hold]
        fw = Forward([trials[i] for i in idx], prior, noise)
        x = truth_vector(fw, muscle)
        base = fw.evaluate(x)
        J = fw.jacobian(x, base)
        at = 0
        for i, keep, rng in zip(idx, fw.keep, base.vf_ranges):
            n = 2 * int(keep.sum())
            matrices[i] = J[at:at + n].T @ J[at:at + n]
            ranges[i] = rng
            at += n
    P = fw.prior_jacobian()
    return Information(protocol, matrices, ranges, P.T @ P, fw.form.nodes, fw.form.free, fw.n_fv)


def fisher_widths(protocol: Protocol, muscle: Muscle | None = None, prior: Prior | None = None,
                  noise: tuple[float, float] | None = None, rate_hz: float = 1000.0) -> Widths:
    """The 95 % half-widths of fv/fv(0) that ``protocol`` gives at ``muscle`` (module doc)."""
    return information(protocol, muscle, prior, noise, rate_hz).widths(range(len(protocol.trials)))
