"""The compiled kernel against the independent reference solver (:mod:`musclepipe.numerics.reference`).

Two computations that share only data (parameters, fv/fl tables, catalogue): the kernel's
fixed-step RK4 in numba (:func:`musclepipe.simulate`) and a plain-Python right-hand side
integrated by scipy's error-controlled DOP853 (rtol 1e-10), restarted at every sample hit,
stimulus and release instant (:func:`musclepipe.numerics.reference.simulate_reference`).  They must agree
on every model of docs/spec.md §5:

* saturation and ending points (docs/spec.md §9, §5.1 of the thesis) within 1e-5 relative, at steady
  state (isometric Models 1 and 5 after 0.6 s; Model 9 at the end of a 0.6 s hold);
* whole trajectories (total length, CE length, SE force, Ia rate, spindle SE length) within
  1e-3 of each signal's range, and the stimulus counts exactly (the hybrid semantics of
  docs/spec.md §2, §4 and §7: sample hits, the 500-tap filter, product / integrated reflex phase,
  stimuli off the 1e-4 s grid at 60 Hz);
* the stiff variant pe_damping = 500 N s/m (docs/spec.md §9, Figs 5.7-5.10; its slow mode has a time
  constant of ~0.5 s, so there the points are compared on the transient), a single twitch, and
  the algebraic spindle chain (spindle_pe_damping = 0, docs/spec.md §6);
* the massless spindle reduction (docs/spec.md §6) against the full chain with three 0.002 g nodes
  solved by Radau: saturation point within 1e-4 relative.

Measured with the thesis parameters (kernel at its default step, `python
benchmarks/reference_agreement.py`): trajectories agree to
<= 2.3e-5 of range, points to <= 1e-6 relative, stimulus counts exactly; refining the kernel's
step shrinks the gap toward the reference, so the residual is the kernel's discretisation
error.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import musclepipe as mp
from musclepipe.model.protocols import ReflexPhase
from musclepipe.numerics.reference import simulate_reference

POINT_RTOL = 1e-5  # saturation / ending points, relative
TRAJ_TOL = 1e-3  # trajectories, fraction of the signal's range
MASSIVE_RTOL = 1e-4  # massless vs massive spindle, saturation point

TRAJ_COLUMNS = ("total_length_mm", "ce_length_mm", "se_force_N", "ia_rate_hz", "spindle_se_length_mm")

# id: (model, frequency Hz, load N, duration s, overrides, keyword options)
CASES = {
    "m1-100Hz": (1, 100, 0.0, 0.6, (), ()),
    "m1-60Hz": (1, 60, 0.0, 0.6, (), ()),
    "m1-60Hz-b500": (1, 60, 0.0, 0.6, (("pe_damping", 500.0),), ()),
    "m1-100Hz-twitch": (1, 100, 0.0, 0.3, (), (("twitch", True),)),
    "m2-60Hz-5N": (2, 60, 5.0, 0.3, (), ()),
    "m3-60Hz-5N": (3, 60, 5.0, 0.4, (), ()),
    "m4-100Hz-5N": (4, 100, 5.0, 0.3, (), ()),
    "m4-100Hz-5N-b500": (4, 100, 5.0, 0.3, (("pe_damping", 500.0),), ()),
    "m5-60Hz": (5, 60, 0.0, 0.6, (), ()),
    "m5-100Hz": (5, 100, 0.0, 0.6, (), ()),
    "m5-100Hz-no-pole-damping": (5, 100, 0.0, 0.6, (("spindle_pe_damping", 0.0),), ()),
    "m6-60Hz-5N": (6, 60, 5.0, 0.4, (), ()),
    "m7-40Hz-10N": (7, 40, 10.0, 0.5, (), ()),
    "m7-40Hz-10N-integrated": (7, 40, 10.0, 0.5, (), (("reflex_phase", ReflexPhase.INTEGRATED),)),
    "m7-100Hz-0N": (7, 100, 0.0, 0.4, (), ()),
    "m8-40Hz-10N": (8, 40, 10.0, 0.5, (), ()),
    "m8-100Hz-0N": (8, 100, 0.0, 0.4, (), ()),
    "m9-60Hz-1N": (9, 60, 1.0, 0.8, (("release_time", 0.6),), ()),
    "m9-100Hz-3N": (9, 100, 3.0, 0.8, (("release_time", 0.6),), ()),
}


@functools.lru_cache(maxsize=None)
def _pair(case: str):
    """(kernel frame, reference frame) of one case, computed once per session."""
    model, f, load, duration, overrides, kw = CASES[case]
    kernel = mp.simulate(model, f, load, duration, dict(overrides), **dict(kw))
    ref = simulate_reference(model, f, load, duration, dict(overrides), **dict(kw))
    return kernel, ref


def _range_deviation(kernel, ref, column: str) -> float:
    """max |kernel - reference| / (max - min of the reference signal)."""
    a = kernel[column].to_numpy()
    b = ref[column].to_numpy()
    span = float(np.max(b) - np.min(b))
    assert span > 0.0, f"{column} does not move: a range comparison would be meaningless"
    return float(np.max(np.abs(a - b))) / span


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_points_match_reference(case):
    """Saturation and ending points (docs/spec.md §9) within 1e-5 relative of the reference.

    For a free muscle with no load (Models 7, 8 at 0 N) the steady SE force is ~0 by
    construction (0.019 N), so its saturation point is compared relative to the SE force's
    range instead of its own size."""
    kernel, ref = _pair(case)
    model, _, load, _, _, _ = CASES[case]
    free_unloaded = mp.MODELS[model].end is mp.End.FREE and load == 0.0
    sat_k, sat_r = mp.saturation_point(kernel), mp.saturation_point(ref)
    end_k, end_r = mp.ending_point(kernel), mp.ending_point(ref)
    if free_unloaded:
        scale = float(ref.se_force_N.max() - ref.se_force_N.min())
    else:
        scale = abs(sat_r)
    assert scale > 1e-3
    assert abs(sat_k - sat_r) <= POINT_RTOL * scale, (sat_k, sat_r)
    assert abs(end_k - end_r) <= POINT_RTOL * abs(end_r), (end_k, end_r)


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_trajectories_match_reference(case):
    """Whole trajectories within 1e-3 of each signal's range; stimulus counts identical.

    The stimulus count is an integer record of the hybrid semantics (docs/spec.md §2, §7): every
    stimulus at t = 0, on the grid, off the grid (60 Hz) or caused by the reflex must be in
    both runs at the same sample."""
    kernel, ref = _pair(case)
    assert len(kernel) == len(ref)
    np.testing.assert_allclose(kernel.time_s.to_numpy(), ref.time_s.to_numpy(), rtol=0, atol=1e-12)
    spindle = mp.MODELS[CASES[case][0]].spindle
    for column in TRAJ_COLUMNS:
        a, b = kernel[column].to_numpy(), ref[column].to_numpy()
        if column == "spindle_se_length_mm" and not spindle:
            assert np.isnan(a).all() and np.isnan(b).all()
            continue
        if column == "ia_rate_hz" and not np.any(b):
            assert not np.any(a), "kernel fires Ia where the reference does not"
            continue
        if column == "total_length_mm" and mp.MODELS[CASES[case][0]].end is mp.End.FIXED:
            assert np.ptp(a) == 0.0 and np.ptp(b) == 0.0  # Ground2 does not move
            continue
        dev = _range_deviation(kernel, ref, column)
        assert dev <= TRAJ_TOL, f"{column}: {dev:.2e} of range"
    np.testing.assert_array_equal(kernel.stimulus_count.to_numpy(), ref.stimulus_count.to_numpy())


def test_reflex_cases_exercise_reflex_and_stop():
    """The reflex runs really fire Ia (40 Hz, 10 N) and the Model 8 stop really engages (100 Hz,
    0 N, docs/spec.md §7): otherwise the reflex/stop comparisons above would test nothing."""
    _, ref7 = _pair("m7-40Hz-10N")
    assert ref7.ia_rate_hz.max() > 10.0
    _, ref8 = _pair("m8-100Hz-0N")
    _, ref7_0 = _pair("m7-100Hz-0N")
    stop = mp.resolve()["spindle_se_stop_length"] * 1e3
    assert ref7_0.spindle_se_length_mm.min() < stop - 1.0  # without the stop the SE goes slack
    assert ref8.spindle_se_length_mm.min() >= stop - 1e-12
    _, integ = _pair("m7-40Hz-10N-integrated")
    assert integ.stimulus_count.iloc[-1] != ref7.stimulus_count.iloc[-1]  # the forms differ


def test_comparison_detects_a_wrong_gain():
    """The point comparison has power: 9.81e-3 N/g instead of 0.01 (docs/spec.md §2) fails it."""
    kernel, _ = _pair("m1-100Hz")
    wrong = simulate_reference(1, 100, 0.0, 0.6, {"newtons_per_gram": 9.81e-3})
    rel = abs(mp.saturation_point(wrong) - mp.saturation_point(kernel)) / mp.saturation_point(kernel)
    assert rel > 100 * POINT_RTOL


@pytest.mark.slow
def test_massless_spindle_matches_massive_chain():
    """docs/spec.md §6: the massless-node reduction gives the saturation point of the full chain.

    Full model: three 0.002 g nodes at Body1 + 15, 23, 25 mm, at rest (the pole and SE springs
    start stretched beyond their slack lengths), integrated by Radau.  The node states get
    their own absolute tolerances (1e-8 m, 1e-2 m/s): node C rings at ~1e5 rad/s with ~3 um
    amplitude, almost undamped, which no massless model has and which does not move the
    bodies; the bodies keep rtol 1e-6 / atol 1e-12."""
    kernel, _ = _pair("m5-100Hz")
    atol = np.array([1e-12, 1e-10] * 3 + [1e-8, 1e-2] * 3)
    full = simulate_reference(5, 100, 0.0, 0.6, spindle_nodes="massive", rtol=1e-6, atol=atol)
    sat_k, sat_f = mp.saturation_point(kernel), mp.saturation_point(full)
    assert abs(sat_k - sat_f) <= MASSIVE_RTOL * abs(sat_f), (sat_k, sat_f)
    end_k, end_f = mp.ending_point(kernel), mp.ending_point(full)
    assert abs(end_k - end_f) <= MASSIVE_RTOL * abs(end_f), (end_k, end_f)
    # the chain in the full model really carries load (the spindle is not a no-op)
    assert full.spindle_force_N.abs().max() > 1e-2
