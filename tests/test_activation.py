"""The excitation-driven activation (the part docs/extending.md adds): da/dt = (u - a) (u / tau_act
+ (1 - u) / tau_deact) (He, Levine & Loeb 1991), CE force = a * ce_max_force * fv * fl.

For a constant excitation u the rate is linear in a, so from a(t0) = a0 the solution is
a(t) = u + (a0 - u) exp(-(t - t0) / tau(u)), 1 / tau(u) = u / tau_act + (1 - u) / tau_deact: with
u = 1 from rest, a(tau_act) = 1 - 1/e exactly.  The kernel samples u at each hit and holds it, so
a step at a sample time is exact too."""

import math

import numpy as np
import pytest

import musclepipe as mp
from musclepipe.errors import InputError
from musclepipe.model.parameters import BY_NAME, resolve, tetanic_mean_force
from musclepipe.numerics.quantities import saturation_point
from musclepipe.numerics.reference import simulate_reference
from musclepipe.numerics.sliced import SlicedRun

TAU_ACT, TAU_DEACT = 0.015, 0.05
RAMP = {"times": [0.0, 0.05, 0.15, 0.2], "levels": [0.0, 1.0, 1.0, 0.2]}


def test_defaults_are_the_stated_ones():
    assert BY_NAME["activation_time_constant"].value == TAU_ACT
    assert BY_NAME["deactivation_time_constant"].value == TAU_DEACT
    # ce_max_force: the mean CE force of the thesis's 100 Hz tetanus, to 0.01 N
    assert BY_NAME["ce_max_force"].value == round(tetanic_mean_force(resolve(), 100.0), 2) == 17.42


def test_step_from_rest_reaches_one_minus_one_over_e_at_tau_act():
    df = mp.simulate(1, 100, 0.0, 0.1, excitation=1.0)
    t = df.time_s.to_numpy()
    assert t[150] == pytest.approx(TAU_ACT, abs=1e-15)
    assert df.activation.iloc[150] == pytest.approx(1.0 - 1.0 / math.e, abs=1e-9)
    np.testing.assert_allclose(df.activation, 1.0 - np.exp(-t / TAU_ACT), rtol=0, atol=1e-9)
    # the CE force is a * ce_max_force (Model 1: no fv, no fl)
    np.testing.assert_allclose(df.ce_force_N, 17.42 * df.activation, rtol=1e-15, atol=0)


def test_a_partial_level_and_a_step_down_follow_the_closed_form():
    u = 0.4
    exc = {"times": [0.0, 0.1, 0.1], "levels": [u, u, 0.0]}
    df = mp.simulate(1, 100, 0.0, 0.3, excitation=exc, overrides={"activation_time_constant": 0.01})
    t = df.time_s.to_numpy()
    rate = u / 0.01 + (1.0 - u) / TAU_DEACT
    up = t <= 0.1 + 1e-12
    np.testing.assert_allclose(df.activation[up], u * (1.0 - np.exp(-t[up] * rate)), rtol=0, atol=1e-9)
    a1 = u * (1.0 - math.exp(-0.1 * rate))
    np.testing.assert_allclose(df.activation[~up], a1 * np.exp(-(t[~up] - 0.1) / TAU_DEACT), rtol=0, atol=1e-9)


def test_full_excitation_holds_the_mean_force_of_the_100_hz_tetanus():
    # Model 1 is linear: the mean of its periodic tetanus is the steady state under the mean
    # CE force, which is what ce_max_force is (to its rounding, 1.5e-4 relative)
    tet = mp.simulate(1, 100, 0.0, 1.0)
    steady = mp.simulate(1, 100, 0.0, 1.0, excitation=1.0)
    last = tet.time_s > 0.9
    mean_tetanus = tet.se_force_N[last].mean()
    assert steady.se_force_N.iloc[-1] == pytest.approx(mean_tetanus, rel=5e-4)
    assert steady.se_force_N.iloc[-1] == pytest.approx(saturation_point(tet), rel=5e-3)


def test_energy_balance_with_excitation():
    for model in (4, 6):
        df = mp.simulate(model, 100, 2.0, 0.3, excitation=RAMP)
        work = df.work_ce_J + df.work_load_J
        residual = work - df.stored_energy_change_J - df.dissipated_J
        assert abs(residual).max() < 1e-5 * (abs(df.work_ce_J).max() + abs(df.work_load_J).max()), model
        assert df.work_ce_J.iloc[-1] > 1e-3  # the CE did work


def test_fourth_order_convergence_under_refinement():
    ref = mp.simulate(4, 100, 2.0, 0.3, excitation=RAMP, substeps=64)
    errs = [np.abs(mp.simulate(4, 100, 2.0, 0.3, excitation=RAMP, substeps=n).total_length_mm
                   - ref.total_length_mm).max() for n in (1, 2, 4)]
    assert errs[0] < 1e-3
    assert errs[0] / errs[1] > 10.0 and errs[1] / errs[2] > 10.0  # 16 for RK4


def test_agrees_with_the_reference_solver():
    k = mp.simulate(4, 100, 2.0, 0.05, excitation=RAMP)
    r = simulate_reference(4, 100, 2.0, 0.05, excitation=RAMP)
    np.testing.assert_allclose(k.activation, r.activation, rtol=0, atol=1e-10)
    np.testing.assert_allclose(k.total_length_mm, r.total_length_mm, rtol=0, atol=2e-5)
    np.testing.assert_allclose(k.se_force_N, r.se_force_N, rtol=0, atol=5e-5)


def test_batch_and_slices_give_the_runs_alone_bit_for_bit():
    specs = [mp.RunSpec(f, load) for f in (60, 100) for load in (0.0, 2.0, 5.0)]
    res = mp.simulate_batch(4, specs, 0.2, excitation=RAMP)
    for spec, r in zip(specs, res):
        alone = mp.simulate(4, spec.frequency, spec.load, 0.2, excitation=RAMP)
        np.testing.assert_array_equal(r.frame.to_numpy(), alone.to_numpy())
    alone = mp.simulate(4, 100, 2.0, 0.2, excitation=RAMP)
    run = SlicedRun(4, 100, 2.0, 0.2, excitation=RAMP)
    rows = np.concatenate([r.copy() for _, r in run.slices(333)], axis=1)
    np.testing.assert_array_equal(rows, alone.drop(columns="time_s").to_numpy().T)


def test_without_an_excitation_there_is_no_activation_column():
    df = mp.simulate(4, 100, 2.0, 0.01)
    assert "activation" not in df.columns and "excitation" not in df.attrs["musclepipe"]
    assert "ce_max_force" not in df.attrs["musclepipe"]["parameters"]
    asked = mp.simulate(4, 100, 2.0, 0.01, columns=["activation", "se_force_N"])
    assert asked.activation.isna().all()
    with_exc = mp.simulate(4, 100, 2.0, 0.01, excitation=0.5)
    assert with_exc.attrs["musclepipe"]["excitation"] == {"times": [0.0], "levels": [0.5]}
    assert with_exc.attrs["musclepipe"]["parameters"]["ce_max_force"] == 17.42


@pytest.mark.parametrize("kwargs, match", [
    ({"excitation": 1.5}, "exceeds the maximum 1"),
    ({"excitation": -0.1}, "must be >= 0"),
    ({"excitation": {"times": [0.0]}}, "needs exactly the keys times and levels"),
    ({"excitation": {"times": [0.0, 1.0], "levels": [0.5]}}, "2 times and 1 levels"),
    ({"excitation": {"times": [0.2, 0.1], "levels": [0.5, 1.0]}}, "times must increase"),
    ({"excitation": 1.0, "twitch": True}, "twitch and excitation"),
    ({"excitation": "high"}, "is not a number"),
])
def test_bad_excitations_are_refused_with_one_line(kwargs, match):
    with pytest.raises(InputError, match=match):
        mp.simulate(4, 100, 2.0, 0.01, **kwargs)


def test_a_reflex_model_refuses_an_excitation():
    with pytest.raises(InputError, match="has a reflex"):
        mp.simulate(7, 100, 2.0, 0.01, excitation=1.0)


def test_a_sweep_config_takes_an_excitation_per_grid():
    from musclepipe.pipeline.chunks import _simulate
    from musclepipe.pipeline.config import ConfigError, config_from_dict
    from musclepipe.pipeline.expand import expand

    raw = {"sweep": {"name": "exc", "models": 4, "frequencies": 100, "loads": [0.0, 2.0], "duration": 0.05,
                     "grid": [{"label": "twitch"}, {"label": "ramp", "excitation": RAMP},
                              {"label": "level", "excitation": 0.5}]}}
    runs = expand(config_from_dict(raw))
    assert [r.excitation for r in runs[:2]] == [None, None]
    assert "excitation" not in runs[0].config and "ce_max_force" not in runs[0].config["parameters"]
    assert runs[2].config["excitation"] == RAMP and runs[2].config["parameters"]["ce_max_force"] == 17.42
    assert runs[4].excitation.levels == (0.5,)
    assert len({r.run_id for r in runs}) == 6 and len({r.group_key() for r in runs}) == 3
    results, _ = _simulate([runs[2], runs[3]])
    run, frame, error = results[0]
    assert run is runs[2] and error is None
    alone = mp.simulate(4, 100, 0.0, 0.05, excitation=RAMP)
    np.testing.assert_array_equal(frame.activation.to_numpy(), alone.activation.to_numpy())
    bad = {"sweep": {**raw["sweep"], "grid": [{"excitation": {"times": [0.0], "level": [1.0]}}]}}
    with pytest.raises(ConfigError, match=r"sweep.grid\[0\].excitation: .*needs exactly the keys"):
        config_from_dict(bad)


def test_the_run_command_takes_an_excitation(tmp_path):
    import pandas as pd
    from typer.testing import CliRunner

    from musclepipe.cli.main import app

    out = tmp_path / "a.parquet"
    res = CliRunner().invoke(app, ["run", "-m", "1", "-f", "100", "-T", "0.05", "--excitation", "1", "-o", str(out)])
    assert res.exit_code == 0, res.output
    df = pd.read_parquet(out)
    assert df.activation.iloc[150] == pytest.approx(1.0 - 1.0 / math.e, abs=1e-9)
    res = CliRunner().invoke(app, ["run", "-m", "1", "-f", "100", "-T", "0.05", "--excitation", "1.5",
                                   "-o", str(tmp_path / "b.parquet")])
    assert res.exit_code == 2 and "excitation" in res.output and not (tmp_path / "b.parquet").exists()
