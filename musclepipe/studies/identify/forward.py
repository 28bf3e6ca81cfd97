"""The output-error model: the unknowns -> Model 9 simulated at every trial's protocol -> the
total length and tendon force interpolated to the data's own time stamps, minus the data,
divided by the noise levels.  The data are never differentiated: every derivative here is of the
simulator's output with respect to an unknown.

The unknown vector is ``[fv unknowns, force scale, free parameter / nominal ...]``.  The force
scale multiplies the fv table (so it stands for gain x fv(0) x fl scale, the one combination the
data fix, §4.3.1 eq. 2.4).  A Jacobian is one :func:`~musclepipe.numerics.solve.simulate_batch`
call: a run per (perturbed unknown, trial), each run with its own fv table
(``RunSpec.relations``) and parameters, so the batch's vector lanes are full.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from musclepipe.errors import InputError
from musclepipe.model.parameters import resolve
from musclepipe.model.relations import THESIS_RELATIONS, Relations
from musclepipe.numerics.solve import RunSpec, auto_substeps, simulate_batch
from musclepipe.studies.identify.fvform import make_form
from musclepipe.studies.identify.prior import Prior
from musclepipe.studies.identify.trials import Trial

MODEL = 9  # quick release (§4.3.9)
COLUMNS = ("total_length_mm", "se_force_N", "ce_velocity_filtered_cm_s")
SCALE_BOUNDS = (0.2, 5.0)
PRIOR_SD = 1.0  # fv/fv(0): the prior table give or take 1 (a node's data sd is ~0.002-0.02)
FD_STEP = 1e-6  # relative forward-difference step; the simulator is smooth in its parameters


@dataclass
class Simulated:
    """One evaluation: whitened residuals and, per trial, the simulated signals at the data times."""

    residuals: np.ndarray
    length: list[np.ndarray]
    force: list[np.ndarray]
    vf_range: tuple[float, float]
    #: per trial: the filtered CE velocity's range up to the trial's last fitted sample (cm/s)
    vf_ranges: list[tuple[float, float]] | None = None


class Forward:
    def __init__(self, trials: list[Trial], prior: Prior, noise: tuple[float, float]):
        self.trials = trials
        self.prior = prior
        self.frequency = trials[0].frequency_hz
        f = self.frequency
        if f not in THESIS_RELATIONS.fl:
            raise InputError(f"no thesis fl table at {f} Hz")
        self.fl = THESIS_RELATIONS.fl[f]
        start = THESIS_RELATIONS.fv.get(f, THESIS_RELATIONS.fv[100])
        self.fv0 = float(THESIS_RELATIONS.fv_factor(f, 0.0)) if f in THESIS_RELATIONS.fv else 1.0
        self.form = make_form(prior.form, prior.nodes(f), start, prior.knots_cm_s)
        self.n_fv = len(self.form.x0)
        self.free = prior.free
        self.names = (*self.form.names, "force_scale", *(p.name for p in self.free))
        self.x0 = np.concatenate([self.form.x0, [1.0], np.ones(len(self.free))])
        self.lower = np.concatenate([self.form.lower, [SCALE_BOUNDS[0]], [p.low / p.nominal for p in self.free]])
        self.upper = np.concatenate([self.form.upper, [SCALE_BOUNDS[1]], [p.high / p.nominal for p in self.free]])
        self.sigma_length, self.sigma_force = noise
        self.set_window(None)
        self.substeps = self._substeps()
        self.calls = 0

    def set_window(self, after_release_s: float | None) -> None:
        """Fit the samples from t = 0 to ``after_release_s`` past each release (None: all).
        Pre-stimulus rest is noise only and never fitted."""
        extra = np.inf if after_release_s is None else after_release_s
        self.keep = [(t.time_s >= 0.0) & (t.time_s <= t.release_time_s + extra) for t in self.trials]
        end = max(float(t.time_s[k][-1]) for t, k in zip(self.trials, self.keep))
        self.duration = end + 2e-4  # the simulation covers the fitted samples and no more

    def _substeps(self) -> int:
        """RK4 steps per sample for the whole box of bounds (the fastest corner), fixed for the
        fit: a step count that changed with the parameters would make the outputs jump."""
        lo = {p.name: p.low for p in self.free}
        hi = {p.name: p.high for p in self.free}
        corner = {**self.prior.base_overrides()}
        for name, pick in (("muscle_mass", lo), ("load_mass", lo), ("se_stiffness", hi), ("pe_stiffness", hi),
                           ("pe_damping", hi)):
            if name in pick:
                corner[name] = pick[name]
        return auto_substeps(resolve(corner))

    def parameters(self, x: np.ndarray) -> dict[str, float]:
        """The physical values of the free parameters at x."""
        return {p.name: p.nominal * float(m) for p, m in zip(self.free, x[self.n_fv + 1:])}

    def ratios(self, x: np.ndarray) -> np.ndarray:
        return self.form.ratios(x[:self.n_fv])

    def _specs(self, x: np.ndarray) -> list[RunSpec]:
        y = self.fv0 * x[self.n_fv] * self.ratios(x)
        rel = Relations(fv={self.frequency: (tuple(self.form.nodes), tuple(y))}, fl={self.frequency: self.fl},
                        source="identify")
        base = {**self.prior.fixed, **self.parameters(x)}
        se_rest = resolve(base)["se_rest_length"]
        specs = []
        for t in self.trials:
            ov = {**base, "release_time": t.release_time_s,
                  "ce_initial_length": t.hold_length_mm * 1e-3 - 2 * se_rest}
            specs.append(RunSpec(self.frequency, t.load_N, ov, rel))
        return specs

    def _simulate(self, xs: list[np.ndarray], columns=COLUMNS) -> list[Simulated]:
        specs = [s for x in xs for s in self._specs(x)]
        self.calls += 1
        results = simulate_batch(MODEL, specs, duration=self.duration, substeps=self.substeps, columns=columns)
        out = []
        n = len(self.trials)
        for k in range(len(xs)):
            res, ls, fs, ranges = [], [], [], []
            for t, keep, r in zip(self.trials, self.keep, results[k * n:(k + 1) * n]):
                if r.frame is None:  # a diverged run: no usable prediction (least_squares backs off)
                    res.append(np.full(2 * int(keep.sum()), 1e6))
                    ls.append(np.full(t.time_s.size, np.nan))
                    fs.append(np.full(t.time_s.size, np.nan))
                    ranges.append((np.inf, -np.inf))
                    continue
                df = r.frame
                ts = df["time_s"].to_numpy()
                L = np.interp(t.time_s, ts, df["total_length_mm"].to_numpy())
                F = np.interp(t.time_s, ts, df["se_force_N"].to_numpy())
                res.append(np.concatenate([(L - t.length_mm)[keep] / self.sigma_length,
                                           (F - t.force_N)[keep] / self.sigma_force]))
                ls.append(L)
                fs.append(F)
                if "ce_velocity_filtered_cm_s" in df:
                    # only up to the trial's last fitted sample: a shorter trial in a batch
                    # simulated to the longest one's end does not explore what comes after
                    vf = df["ce_velocity_filtered_cm_s"].to_numpy()[ts <= t.time_s[keep][-1]]
                    ranges.append((float(vf.min()), float(vf.max())))
            lo = min((a for a, _ in ranges), default=np.inf)
            hi = max((b for _, b in ranges), default=-np.inf)
            out.append(Simulated(np.concatenate(res), ls, fs, (lo, hi), ranges or None))
        return out

    def evaluate(self, x: np.ndarray) -> Simulated:
        return self._simulate([np.asarray(x, float)])[0]

    def prior_residuals(self, x: np.ndarray) -> np.ndarray:
        """A weak prior on the fv unknowns, (u - u_prior) / PRIOR_SD: it keeps the nodes the data
        never reach at the prior table and its interval (wide: never claimed identified), and
        barely touches the nodes the data pin (their data sd is ~100 x smaller)."""
        return (x[:self.n_fv] - self.form.x0) / PRIOR_SD

    def prior_jacobian(self) -> np.ndarray:
        P = np.zeros((self.n_fv, len(self.x0)))
        P[np.arange(self.n_fv), np.arange(self.n_fv)] = 1.0 / PRIOR_SD
        return P

    def active(self, x: np.ndarray, vf_range: tuple[float, float]) -> np.ndarray:
        """Unknowns the outputs can depend on at x (fv nodes the filtered velocity never reaches
        have an exactly zero column)."""
        return np.concatenate([self.form.support(*vf_range), np.ones(1 + len(self.free), bool)])

    def jacobian(self, x: np.ndarray, base: Simulated) -> np.ndarray:
        """Forward differences of the whitened residuals, every active column in one batch."""
        x = np.asarray(x, float)
        cols = np.flatnonzero(self.active(x, base.vf_range))
        steps, xs = [], []
        for j in cols:
            h = FD_STEP * max(1.0, abs(x[j]))
            if x[j] + h > self.upper[j]:
                h = -h
            e = x.copy()
            e[j] += h
            steps.append(h)
            xs.append(e)
        J = np.zeros((base.residuals.size, x.size))
        for j, h, sim in zip(cols, steps, self._simulate(xs, columns=COLUMNS[:2])):
            J[:, j] = (sim.residuals - base.residuals) / h
        return J
