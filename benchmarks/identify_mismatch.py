"""Systematic model error of the identify fit, measured at zero noise (docs/identify.md):
``python benchmarks/identify_mismatch.py [--seeds 4]``.

For hidden muscles (:func:`~musclepipe.studies.identify.synthetic.hidden_muscle`, thesis protocol
at 100 Hz, 1 kHz off the solver's grid) the data are made noise-free; the fit's forward model
(:class:`~musclepipe.studies.identify.forward.Forward`, its own RK4 step count) is evaluated at
the truth.  Any nonzero residual there is model mismatch; its effect on the estimate, to first
order, is the Gauss-Newton step -(J^T J)^-1 J^T r at the truth, printed in units of the
linearised sd that 1 um and 1 % Fmax noise give.  Cases: data integrated with the simulator's own
step count (``refine 1``, what the synthetic data used before) and 4 x finer (``refine 4``, now);
and, on the latter, the held length read 1.25 sigma_L / sqrt(n_hold) off (the sd of the median
the fit takes it from, an error the intervals ignore).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from musclepipe.model.parameters import resolve
from musclepipe.numerics.solve import auto_substeps
from musclepipe.studies.identify.forward import Forward
from musclepipe.studies.identify.prior import default_prior
from musclepipe.studies.identify.synthetic import hidden_muscle, isometric_force, thesis_trials
from musclepipe.studies.identify.trials import Trial


@dataclasses.dataclass(frozen=True)
class _Shifted(Trial):
    shift_mm: float = 0.0

    @property
    def hold_length_mm(self) -> float:
        return super().hold_length_mm + self.shift_mm


def bias_over_sd(trials, muscle, sig):
    prior = default_prior()
    fw = Forward(trials, prior, sig)
    xt = np.concatenate([np.asarray(muscle.ratios)[fw.form.free], [muscle.fv0 / fw.fv0],
                         [muscle.parameters[p.name] / p.nominal for p in prior.free]])
    s = fw.evaluate(xt)
    J = np.vstack([fw.jacobian(xt, s), fw.prior_jacobian()])
    act = np.linalg.norm(J, axis=0) > 0
    Ja, r = J[:, act], np.concatenate([s.residuals, np.zeros(fw.n_fv)])
    cov = np.linalg.pinv(Ja.T @ Ja)
    z = (-cov @ Ja.T @ r) / np.sqrt(np.diag(cov))
    names = list(np.array(fw.names)[act])
    params = [i for i, n in enumerate(names) if not n.startswith("fv")]
    return fw.substeps, float(np.sqrt(np.mean(s.residuals ** 2))), z[names.index("fv@5.5")], np.max(np.abs(z[params]))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--first", type=int, default=1000)
    args = ap.parse_args()
    print("| seed | data RK4 steps/sample | fit's | case | rms residual at truth (noise units) "
          "| bias/sd fv(5.5) | largest abs bias/sd, parameters |\n|---|---|---|---|---|---|---|")
    for seed in range(args.first, args.first + args.seeds):
        muscle = hidden_muscle(np.random.default_rng(seed))
        own = auto_substeps(resolve(muscle.overrides()))
        for refine in (1, 4):
            fmax = isometric_force(muscle, refine=refine)
            trials = thesis_trials(muscle, np.random.default_rng(seed), length_noise_mm=0.0, force_noise_frac=0.0,
                                   refine=refine)
            sig = (1e-3, 0.01 * fmax)
            cases = [(f"refine {refine}", trials)]
            if refine == 4:
                n_hold = int(np.sum(trials[0].time_s < trials[0].release_time_s))
                d = 1.25 * sig[0] / np.sqrt(n_hold)
                cases.append((f"refine 4, held length +{d * 1e6:.2g} nm",
                              [_Shifted(**dataclasses.asdict(t), shift_mm=d) for t in trials]))
            for label, tr in cases:
                fit_steps, rms, z_fv, z_p = bias_over_sd(tr, muscle, sig)
                print(f"| {seed} | {own * refine} | {fit_steps} | {label} | {rms:.2g} | {z_fv:+.2f} | {z_p:.2f} |",
                      flush=True)


if __name__ == "__main__":
    main()
