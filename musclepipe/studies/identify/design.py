"""How well a quick-release protocol pins fv, before anyone runs it: the Fisher information of the
output-error fit (:mod:`musclepipe.studies.identify.fit`) at a nominal muscle.

For a protocol (hold length, loads, release time) the nominal muscle's trials are simulated
noise-free, the whitened Jacobian J of the fit is taken at the truth (one ``simulate_batch``
call), and the 95 % half-widths of fv/fv(0) at the nodes follow from (J^T J + prior)^-1, with the
fit's weak prior on the fv unknowns.  Nodes outside the filtered velocities the protocol
explores are reported but would not be claimed identified.  The thesis's nominal muscle is the
default; a design is only as good as the nominal guess, so it should be checked on hidden
muscles (``benchmarks/identify_coverage.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from musclepipe.model.parameters import resolve
from musclepipe.studies.identify.fit import Z95
from musclepipe.studies.identify.forward import Forward
from musclepipe.studies.identify.prior import Prior, default_prior
from musclepipe.studies.identify.synthetic import Muscle, isometric_force, run_protocol
from musclepipe.studies.identify.trials import measured
from musclepipe.model.relations import THESIS_RELATIONS


@dataclass(frozen=True)
class Protocol:
    name: str
    loads_N: tuple[float, ...]
    hold_ce_m: float | None = None  # CE length at the clamp (None: the thesis's 40 mm, total 50 mm)
    release_s: float = 1.0
    duration_s: float = 1.2


@dataclass(frozen=True)
class Widths:
    protocol: Protocol
    nodes: np.ndarray
    half_width: np.ndarray  # 95 %, in fv(0)
    vf_range: tuple[float, float]

    @property
    def explored(self) -> np.ndarray:
        return (self.nodes >= self.vf_range[0]) & (self.nodes <= self.vf_range[1])


def nominal_muscle(frequency: int = 100) -> Muscle:
    x, y = THESIS_RELATIONS.fv[frequency]
    fv0 = float(THESIS_RELATIONS.fv_factor(frequency, 0.0))
    p = resolve()
    return Muscle(frequency, tuple(x), tuple(v / fv0 for v in y), fv0,
                  {k: p[k] for k in ("se_stiffness", "pe_damping", "pe_stiffness", "muscle_mass", "load_mass")})


def fisher_widths(protocol: Protocol, muscle: Muscle | None = None, prior: Prior | None = None,
                  length_noise_mm: float = 1e-3, force_noise_frac: float = 0.01, rate_hz: float = 1000.0) -> Widths:
    muscle = nominal_muscle() if muscle is None else muscle
    prior = default_prior() if prior is None else prior
    fmax = isometric_force(muscle, protocol.hold_ce_m, protocol.release_s)
    frames = run_protocol(muscle, protocol.loads_N, protocol.hold_ce_m, protocol.release_s, protocol.duration_s)
    trials = [measured(fr, f"load{j}", None, rate_hz) for j, fr in enumerate(frames)]
    fw = Forward(trials, prior, (length_noise_mm, force_noise_frac * fmax))
    x = np.concatenate([np.array(muscle.ratios)[fw.form.free], [muscle.fv0 / fw.fv0],
                        [muscle.parameters[p.name] / p.nominal for p in fw.free]])
    base = fw.evaluate(x)
    J = np.vstack([fw.jacobian(x, base), fw.prior_jacobian()])
    cov = np.linalg.pinv(J.T @ J)
    sd = np.zeros(fw.form.nodes.size)
    sd[fw.form.free] = np.sqrt(np.diag(cov)[:fw.n_fv])
    return Widths(protocol, fw.form.nodes, Z95 * sd, base.vf_range)
