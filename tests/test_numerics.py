"""Numerical verification of the kernel (docs/verification.md).

Energy balance from work terms integrated inside the kernel, fourth-order convergence under
refinement of the internal step, 1e-5 agreement of the default step with the refined limit,
and stability on the stiff variants the thesis shows.
"""


import numpy as np
import pytest

import musclepipe as mp


def _residual(df):
    work = df.work_ce_J.to_numpy() + df.work_load_J.to_numpy()
    res = work - df.stored_energy_change_J.to_numpy() - df.dissipated_J.to_numpy()
    scale = np.max(np.abs(df.work_ce_J.to_numpy())) + np.max(np.abs(df.work_load_J.to_numpy()))
    return np.max(np.abs(res)) / scale, scale


@pytest.mark.parametrize("model,frequency,load,overrides", [
    (1, 100, 0.0, ()), (1, 20, 0.0, (("pe_damping", 0.0),)), (2, 100, 1.0, ()), (4, 60, 5.0, ()),
    (5, 100, 0.0, ()), (5, 100, 0.0, (("spindle_pe_damping", 0.0),)), (7, 40, 10.0, ()),
    (8, 100, 0.0, ()), (9, 60, 2.0, ()), (1, 100, 0.0, (("pe_damping", 500.0),)),
])
def test_energy_balance(run, model, frequency, load, overrides):
    """Work of CE and load = change of kinetic + elastic energy + damper dissipation."""
    df = run(model, frequency, load, None, overrides)
    rel, scale = _residual(df)
    assert scale > 1e-3  # the run does work
    assert rel < 1e-4


def test_energy_balance_can_fail():
    """The check detects a wrong physics: dropping the damper's dissipation breaks it."""
    df = mp.simulate(1, 100)
    broken = df.assign(dissipated_J=0.0)
    assert _residual(broken)[0] > 1e-2


def _errors(model, frequency, load, duration, ns, ref_n):
    ref = mp.simulate(model, frequency, load, duration, substeps=ref_n)
    out = []
    for n in ns:
        df = mp.simulate(model, frequency, load, duration, substeps=n)
        out.append(max(abs(df.ce_length_mm - ref.ce_length_mm).max(), abs(df.total_length_mm - ref.total_length_mm).max()))
    return np.array(out)


@pytest.mark.parametrize("model,frequency,load", [(1, 60, 0.0), (2, 100, 1.0)])
def test_convergence_order_is_four(model, frequency, load):
    """Halving the RK4 step divides the error by ~16 (stimuli located exactly, so no order loss)."""
    errs = _errors(model, frequency, load, 0.3, [1, 2, 4], 32)
    orders = np.log2(errs[:-1] / errs[1:])
    assert np.all(orders > 3.5), (errs, orders)
    assert np.all(orders < 5.0), (errs, orders)  # pre-asymptotic: 4.6, 4.3 measured


@pytest.mark.parametrize("model,frequency,load", [(1, 60, 0.0), (4, 100, 5.0), (5, 40, 0.0), (9, 60, 2.0), (7, 40, 10.0)])
def test_default_step_within_1e5_of_refined_limit(run, model, frequency, load):
    default = run(model, frequency, load)
    fine = run(model, frequency, load, None, (), substeps=16)
    for q in (mp.saturation_point, mp.ending_point):
        assert abs(q(default) / q(fine) - 1.0) < 1e-5


def test_stiff_damping_is_stable_and_accurate():
    """pe_damping = 500 N s/m: eigenvalue ~ -1e5 1/s, outside RK4's interval at one step."""
    p = dict(mp.resolve({"pe_damping": 500.0}))
    assert mp.auto_substeps(p) >= 4
    with pytest.raises(mp.SimulationDiverged, match="t="):
        mp.simulate(1, 100, overrides={"pe_damping": 500.0}, substeps=1)
    a = mp.simulate(1, 100, overrides={"pe_damping": 500.0}, twitch=True)
    b = mp.simulate(1, 100, overrides={"pe_damping": 500.0}, twitch=True, substeps=64)
    assert abs(a.se_force_N - b.se_force_N).max() < 1e-6 * abs(b.se_force_N).max()


def test_stimulus_count_matches_frequency():
    for f in mp.FREQUENCIES_HZ:
        df = mp.simulate(1, f, duration=1.0)
        # stimuli at t = n / f for n = 0 .. f (t = 1.0 s is the last sample)
        assert df.stimulus_count.iloc[-1] == f + 1
    assert mp.simulate(1, 60, twitch=True).stimulus_count.iloc[-1] == 1


def test_filter_is_a_500_tap_moving_average_of_the_sampled_velocity():
    df = mp.simulate(2, 100, 1.0, duration=0.2)
    v = df.ce_velocity_cm_s.to_numpy()
    ma = np.convolve(v, np.ones(500) / 500.0)[: len(v)]  # zero initial history
    assert np.max(np.abs(ma - df.ce_velocity_filtered_cm_s.to_numpy())) < 1e-9 * np.max(np.abs(v))


def test_fv_lookup_extrapolates_linearly():
    from musclepipe.model.relations import fl, fv
    assert fv(100, 50.0) == pytest.approx(-0.0357 / 5.5 * 6.0)
    assert fv(100, -60.0) == pytest.approx(1.3)
    assert fv(80, 40.0) < 0
    assert fl(100, 0.55) == 0.0 and fl(100, 1.0) == 1.0 and fl(100, 1.45) == 0.0
    assert fl(100, 0.85) == pytest.approx(-6.25 * 0.85**2 + 12.5 * 0.85 - 5.25, abs=0.02)


def test_release_at_a_stimulus_instant_is_not_delayed():
    """Model 9 with release_time on a 60 Hz stimulus (between sample hits): the release happens
    there, as it does an instant earlier, not at the next hit."""
    at = mp.simulate(9, 60, 2.0, duration=1.03, overrides={"release_time": 61 / 60})
    before = mp.simulate(9, 60, 2.0, duration=1.03, overrides={"release_time": 61 / 60 - 1e-9})
    assert at.total_length_mm.iloc[10167] != 50.0
    assert abs(at.total_length_mm - before.total_length_mm).max() < 1e-6


def test_sim_options_are_the_keywords_as_one_frozen_value():
    import dataclasses

    from musclepipe.errors import InputError
    from musclepipe.numerics.options import SimOptions
    from musclepipe.numerics.sliced import SlicedRun

    opts = SimOptions(duration=0.05, columns=["ce_length_mm", "se_force_N"], substeps=2, reflex_phase="integrated")
    assert opts.columns == ("ce_length_mm", "se_force_N") and opts.substeps == 2  # checked and normalised
    by_kw = mp.simulate(7, 40, 2.0, 0.05, columns=["se_force_N", "ce_length_mm"], substeps=2,
                        reflex_phase="integrated")
    np.testing.assert_array_equal(mp.simulate(7, 40, 2.0, options=opts).to_numpy(), by_kw.to_numpy())
    batch = mp.simulate_batch(7, [mp.RunSpec(40, 2.0)], options=opts)
    np.testing.assert_array_equal(batch[0].frame.to_numpy(), by_kw.to_numpy())
    rows = np.concatenate([r.copy() for _, r in SlicedRun(7, 40, 2.0, options=opts).slices(97)], axis=1)
    np.testing.assert_array_equal(rows, by_kw.drop(columns="time_s").to_numpy().T)
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.substeps = 3  # type: ignore[misc]
    with pytest.raises(InputError, match="not both"):
        mp.simulate(7, 40, 2.0, options=opts, substeps=4)
    with pytest.raises(InputError, match="substeps"):
        SimOptions(substeps=0)
    with pytest.raises(InputError, match="unknown column"):
        SimOptions(columns=["se_force"])
    with pytest.raises(InputError, match="is not a SimOptions"):
        mp.simulate(7, 40, 2.0, options={"substeps": 2})
