"""Synthetic experiments on a hidden muscle, to test the estimator on truth it is not given.

:func:`hidden_muscle` draws a muscle: fv/fv(0) at every node but 0 moved by 5-15 %
(random sign) from the thesis table and fv(0) by up to 10 %; k_SE, b, k_PE and the muscle mass
scaled by U(0.8, 1.2), the load mass by U(0.95, 1.05).  :func:`thesis_trials` runs the thesis's
protocol on it (§4.3.9: held at 50 mm, released at 1 s, loads 0.05..0.95 of the isometric force
measured in the hold) and returns what a rig would record: noisy samples at 1 kHz, off the
solver's grid, as plain :class:`~musclepipe.studies.identify.trials.Trial` arrays.

The data stand for a real muscle, i.e. the model's continuous-time solution, so they are
integrated with :data:`TRUTH_SUBSTEPS` times the RK4 steps the simulator would pick by itself
(:func:`~musclepipe.numerics.solve.auto_substeps`): finer than the estimator's own step count
(the bounds' fastest corner, 2 steps a sample with the default prior).  With the simulator's
own count (1 step a sample for most hidden muscles) the data carried that discretisation error,
a model error of -0.38 sd at fv(5.5 cm/s) (seed 1001) that the intervals do not account for
(``python benchmarks/identify_mismatch.py``; docs/identify.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from musclepipe.model.relations import THESIS_RELATIONS, Relations, interp_extrap
from musclepipe.numerics.quantities import saturation_point
from musclepipe.numerics.solve import RunSpec, auto_substeps, simulate_batch
from musclepipe.model.parameters import resolve
from musclepipe.studies.identify.fvform import dense_grid
from musclepipe.studies.identify.protocol import Protocol
from musclepipe.studies.identify.trials import Trial, measured

LOAD_FRACTIONS = (0.05, 0.2, 0.35, 0.5, 0.65, 0.8, 0.95)  # the thesis's loads, fractions of Fmax
#: RK4 steps of the data, in multiples of auto_substeps (module doc); the fit's 2 steps a sample
#: against these: a bias <= 0.03 sd (benchmarks/identify_mismatch.py)
TRUTH_SUBSTEPS = 4
SCALED = {"se_stiffness": 0.2, "pe_damping": 0.2, "pe_stiffness": 0.2, "muscle_mass": 0.2, "load_mass": 0.05}


@dataclass(frozen=True)
class Muscle:
    frequency: int
    nodes: tuple[float, ...]
    ratios: tuple[float, ...]  # the hidden fv/fv(0) at the nodes
    fv0: float
    parameters: dict
    filter_taps: int = 500

    @property
    def relations(self) -> Relations:
        f = self.frequency
        return Relations(fv={f: (self.nodes, tuple(self.fv0 * r for r in self.ratios))},
                         fl={f: THESIS_RELATIONS.fl[f]}, source="hidden muscle")

    def overrides(self) -> dict:
        return {**self.parameters, "filter_taps": float(self.filter_taps)}

    def ratio_at(self, v) -> np.ndarray:
        """The hidden fv/fv(0) at velocities v (cm/s), as the simulator reads its table."""
        return interp_extrap(self.nodes, self.ratios, v)


#: the dense grid a continuous hidden fv is tabulated on (cm/s): half the spacing of the fit's own
#: (fvform.dense_grid), so the data's curve is 4 x closer to the continuous one than the fit's
DENSE_CM_S = tuple(float(v) for v in dense_grid(0.5))


def hill_curve(v, vmax: float, k: float, fecc: float, ve: float) -> np.ndarray:
    """fv/fv(0): Hill (1938), (f + k)(v + k vmax) = (1 + k) k vmax, for shortening (v > 0);
    1 + (fecc - 1) (-v) / (ve - v) for lengthening (the FitzHugh (1977) / Katz (1939) saturating
    branch, from 1 at v = 0 to the plateau fecc)."""
    v = np.asarray(v, float)
    vs, vl = np.maximum(v, 0.0), np.minimum(v, 0.0)
    short = (1 + k) * k * vmax / (vs + k * vmax) - k
    length = 1 + (fecc - 1) * (-vl) / (ve - vl)
    return np.where(v >= 0, short, length)


def hill_muscle(rng: np.random.Generator, frequency: int = 100) -> tuple[Muscle, tuple[float, ...]]:
    """A hidden muscle whose fv is a continuous Hill curve (vmax U(35, 55) cm/s, k U(0.2, 0.4),
    eccentric plateau U(1.3, 1.6) reached at U(3, 8) cm/s), tabulated on :data:`DENSE_CM_S`; the other
    parameters drawn as :func:`hidden_muscle` does.  Also the Hill parameters."""
    base = hidden_muscle(rng, frequency)
    h = (rng.uniform(35, 55), rng.uniform(0.2, 0.4), rng.uniform(1.3, 1.6), rng.uniform(3, 8))
    ratios = tuple(float(r) for r in hill_curve(DENSE_CM_S, *h))
    return Muscle(frequency, DENSE_CM_S, ratios, base.fv0, base.parameters, base.filter_taps), h


def sagged(muscle: Muscle, depth: float = 0.002) -> Muscle:
    """The muscle with fv lowered by ``depth`` x fv(0) halfway between its nodes (the table then
    has the midpoints as nodes too): a shape no table on the original nodes can take."""
    x = np.asarray(muscle.nodes, float)
    y = np.asarray(muscle.ratios, float)
    mid = 0.5 * (x[1:] + x[:-1])
    xs = np.sort(np.concatenate([x, mid]))
    ys = interp_extrap(x, y, xs) - np.isin(xs, mid) * depth
    return Muscle(muscle.frequency, tuple(map(float, xs)), tuple(map(float, ys)), muscle.fv0, muscle.parameters,
                  muscle.filter_taps)


def off_prior(muscle: Muscle, scale: dict | None = None) -> Muscle:
    """The muscle with parameters scaled outside the default prior's +-25 % (default: the
    tendon stiffness x 1.4, the parallel damper x 0.6, both relative to the thesis values)."""
    scale = {"se_stiffness": 1.4, "pe_damping": 0.6} if scale is None else scale
    p = resolve()
    params = {**muscle.parameters, **{k: p[k] * v for k, v in scale.items()}}
    return Muscle(muscle.frequency, muscle.nodes, muscle.ratios, muscle.fv0, params, muscle.filter_taps)


def hidden_muscle(rng: np.random.Generator, frequency: int = 100, filter_taps: int = 500) -> Muscle:
    x, y = THESIS_RELATIONS.fv[frequency]
    fv0 = float(THESIS_RELATIONS.fv_factor(frequency, 0.0))
    r = np.array(y) / fv0
    move = rng.uniform(0.05, 0.15, r.size) * rng.choice([-1.0, 1.0], r.size)
    ratios = np.where(np.array(x) == 0.0, 1.0, r * (1 + move) + np.where(r == 0, move, 0.0))
    p = resolve()
    params = {k: p[k] * rng.uniform(1 - w, 1 + w) for k, w in SCALED.items()}
    return Muscle(frequency, tuple(x), tuple(float(v) for v in ratios), fv0 * rng.uniform(0.9, 1.1), params,
                  filter_taps)


def run_protocol(muscle: Muscle, loads, hold_ce_m: float | None = None, release_s: float = 1.0,
                 duration: float = 1.2, columns=("total_length_mm", "se_force_N"), refine: int = TRUTH_SUBSTEPS):
    """The muscle's Model 9 frames at the loads (N), with ``refine`` x the simulator's own RK4 step
    count (module doc)."""
    ov = {**muscle.overrides(), "release_time": release_s}
    if hold_ce_m is not None:
        ov["ce_initial_length"] = hold_ce_m
    specs = [RunSpec(muscle.frequency, float(q), ov) for q in loads]
    substeps = int(refine) * auto_substeps(resolve(ov))
    res = simulate_batch(9, specs, duration=duration, columns=columns, relations=muscle.relations, substeps=substeps)
    return [r.frame for r in res]


def isometric_force(muscle: Muscle, hold_ce_m: float | None = None, release_s: float = 1.0,
                    refine: int = TRUTH_SUBSTEPS) -> float:
    """The saturation point of the hold (Table 5.5's measure), as the experimenter measures it."""
    frame = run_protocol(muscle, [0.0], hold_ce_m, release_s, duration=release_s + 0.05, columns=("se_force_N",),
                         refine=refine)[0]
    return saturation_point(frame)


def thesis_trials(muscle: Muscle, rng: np.random.Generator, fractions=LOAD_FRACTIONS, length_noise_mm: float = 1e-3,
                  force_noise_frac: float = 0.01, rate_hz: float = 1000.0, offset_s: float = 3.5e-4,
                  duration: float = 1.2, refine: int = TRUTH_SUBSTEPS, rho: float = 0.0) -> list[Trial]:
    """Noisy trials of the thesis protocol on ``muscle`` (module doc); noise in 1 um and 1 % of
    the measured isometric force by default, AR(1) with lag-1 correlation ``rho`` (0: white)."""
    fmax = isometric_force(muscle, refine=refine)
    frames = run_protocol(muscle, [q * fmax for q in fractions], duration=duration, refine=refine)
    return [measured(fr, f"load{j}", rng, rate_hz, length_noise_mm, force_noise_frac * fmax, offset_s, rho)
            for j, fr in enumerate(frames)]


def protocol_frames(muscle: Muscle, protocol: Protocol, refine: int = TRUTH_SUBSTEPS,
                    columns=("total_length_mm", "se_force_N")) -> list:
    """Noise-free frames of every trial of ``protocol`` on ``muscle``, each cut at its record's end;
    the loads are the protocol's fractions of the isometric force measured at each clamp setting."""
    r = protocol.release_s
    frames: list = [None] * len(protocol.trials)
    for hold in protocol.holds:
        idx = [i for i, t in enumerate(protocol.trials) if t.ce_initial_m == hold]
        fiso = isometric_force(muscle, hold, r, refine=refine)
        end = r + max(protocol.trials[i].post_s for i in idx)
        runs = run_protocol(muscle, [protocol.trials[i].load_fraction * fiso for i in idx], hold, r, end, columns,
                            refine)
        for i, fr in zip(idx, runs):
            cut = fr[fr["time_s"] <= r + protocol.trials[i].post_s + 1e-9]
            cut.attrs = fr.attrs
            frames[i] = cut
    return frames


def protocol_trials(muscle: Muscle, protocol: Protocol, rng: np.random.Generator | None, length_noise_mm: float = 1e-3,
                    force_noise_frac: float = 0.01, rate_hz: float = 1000.0, offset_s: float = 3.5e-4,
                    refine: int = TRUTH_SUBSTEPS, rho: float = 0.0) -> list[Trial]:
    """Trials of any protocol on ``muscle`` as a rig records them (as :func:`thesis_trials`); the
    force noise is ``force_noise_frac`` of the isometric force at the thesis's clamp (50 mm),
    i.e. one transducer whatever the protocol."""
    sigma_f = force_noise_frac * isometric_force(muscle, refine=refine)
    return [measured(fr, f"trial{j}", rng, rate_hz, length_noise_mm, sigma_f, offset_s, rho)
            for j, fr in enumerate(protocol_frames(muscle, protocol, refine))]
