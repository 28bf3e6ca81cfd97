"""The twitch varied as a whole (eq. 4.1): ``twitch_time_scale`` and ``twitch_amplitude_scale``.

At 1 (the default) every run is the thesis's, bit for bit, with the run id it had before the
factors existed; away from 1 a factor is exactly the same run as its constants set by hand."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

import musclepipe as mp
from musclepipe.model.parameters import BY_NAME, resolve
from musclepipe.model.thesis import reference_tables
from musclepipe.pipeline.config import Output
from musclepipe.pipeline.expand import make_run
from musclepipe.studies.sensitivity.twitch import mean_twitch, no_pull_fraction, twitch_constants, warnings_for

ONES = {"twitch_time_scale": 1.0, "twitch_amplitude_scale": 1.0}
#: main's bits before the factors existed (sha256 of se_force_N, ce_length_mm,
#: ce_velocity_filtered_cm_s of simulate(model, 20, 0.0, 0.3), first 16 hex digits) and its run ids
#: (make_run(1, 100, ...) with no overrides; make_run(9, 20, ...) with se_stiffness = 1200)
MAIN_DIGEST = {1: "607a3600096943fe", 9: "9fc5aca62c6c0842"}
MAIN_RUN_IDS = ("e6f3104205cf571c", "ac7cc1caf384b193")


def _digest(df) -> str:
    h = hashlib.sha256()
    for c in ("se_force_N", "ce_length_mm", "ce_velocity_filtered_cm_s"):
        h.update(np.ascontiguousarray(df[c].to_numpy()).tobytes())
    return h.hexdigest()[:16]


def test_factors_are_parameters_with_unit_source_and_default_one():
    for name in ONES:
        p = BY_NAME[name]
        assert p.value == 1.0 and p.unit == "1" and "eq. 4.1" in p.source and p.positive
    assert resolve() == resolve(ONES)  # the same set, twitch constants included
    with pytest.raises(mp.InputError, match="twitch_time_scale.*must be > 0"):
        resolve({"twitch_time_scale": 0})


@pytest.mark.parametrize("model", [1, 9])
def test_default_and_factors_at_one_give_mains_bits(model):
    default = mp.simulate(model, 20, 0.0, 0.3)
    ones = mp.simulate(model, 20, 0.0, 0.3, overrides=ONES)
    assert _digest(default) == MAIN_DIGEST[model]
    assert _digest(ones) == MAIN_DIGEST[model]


def test_default_run_ids_are_mains():
    out = Output()
    assert make_run(1, 100, 0.0, None, False, None, "product", None, overrides={}, output=out).run_id == MAIN_RUN_IDS[0]
    assert make_run(9, 20, 0.0, None, False, None, "product", None, overrides={"se_stiffness": 1200.0},
                    output=out).run_id == MAIN_RUN_IDS[1]
    assert make_run(1, 100, 0.0, None, False, None, "product", None, overrides=ONES, output=out).run_id == MAIN_RUN_IDS[0]
    scaled = make_run(1, 100, 0.0, None, False, None, "product", None, overrides={"twitch_time_scale": 1.1}, output=out)
    assert scaled.run_id != MAIN_RUN_IDS[0] and scaled.config["parameters"]["twitch_time_scale"] == 1.1


def test_table_5_1_with_the_factors_at_one():
    ref = reference_tables()
    for r in ref[ref.table == 5.1].itertuples():
        f = int(r.frequency_hz)
        sat = mp.saturation_point(mp.simulate(1, f, 0.0, overrides=ONES))
        assert sat == mp.saturation_point(mp.simulate(1, f, 0.0))
        assert abs(sat - r.value) <= r.tolerance_abs, (f, sat, r.value)


def test_a_factor_is_its_constants_set_by_hand():
    s, k = 1.15, 0.9
    by_factor = mp.simulate(1, 60, 0.0, 0.3, overrides={"twitch_time_scale": s, "twitch_amplitude_scale": k})
    by_hand = mp.simulate(1, 60, 0.0, 0.3, overrides={
        "twitch_tau1": 0.0326 * s, "twitch_tau2": 0.034 * s, "twitch_a1": 48144.0 * k, "twitch_a2": 45845.0 * k})
    assert np.array_equal(by_factor.se_force_N.to_numpy(), by_hand.se_force_N.to_numpy())
    assert not np.array_equal(by_factor.se_force_N.to_numpy(), mp.simulate(1, 60, 0.0, 0.3).se_force_N.to_numpy())
    meta = by_factor.attrs["musclepipe"]
    assert meta["overrides"] == {"twitch_time_scale": s, "twitch_amplitude_scale": k}
    assert meta["parameters"]["twitch_tau1"] == 0.0326 * s  # the constants the kernel used


def test_amplitude_factor_scales_the_force_of_model_1_exactly():
    """Model 1 is linear in the CE force from rest (docs/spec.md §2): a factor k on both amplitudes is
    k on the force, to rounding."""
    base = mp.simulate(1, 100, 0.0, 0.3).se_force_N.to_numpy()
    big = mp.simulate(1, 100, 0.0, 0.3, overrides={"twitch_amplitude_scale": 1.2}).se_force_N.to_numpy()
    np.testing.assert_allclose(big, 1.2 * base, rtol=1e-9, atol=1e-12)


def test_mean_twitch_matches_the_integral_of_eq_4_1():
    c = twitch_constants([], np.zeros((1, 0)))
    for f in (20, 100):
        t = np.linspace(0, 1 / f, 200_001)
        h = 48144 * np.exp(-t / 0.0326) - 45845 * np.exp(-t / 0.034)
        integral = np.sum((h[1:] + h[:-1]) / 2 * np.diff(t)) * f
        assert mean_twitch(c, f)[0] == pytest.approx(integral, rel=1e-8)


def test_the_split_box_warns_and_the_whole_twitch_does_not():
    """+-20 % on tau1 and tau2 apart leaves eq. 4.1's twitch at 20 Hz in a large part of the box
    (the issue measured 40 %); the factors at +-20 % never do."""
    rng = np.random.default_rng(0)
    split = np.c_[rng.uniform(0.0326 * 0.8, 0.0326 * 1.2, 20_000), rng.uniform(0.034 * 0.8, 0.034 * 1.2, 20_000)]
    frac = no_pull_fraction(["twitch_tau1", "twitch_tau2"], split, 20)
    assert 0.3 < frac < 0.5, frac
    assert no_pull_fraction(["twitch_tau1", "twitch_tau2"], split, 100) < frac
    (line,) = warnings_for(["twitch_tau1", "twitch_tau2"], split, [20])
    assert line.startswith("warning: at 20 Hz") and f"{frac:.1%}" in line
    whole = rng.uniform(0.8, 1.2, (20_000, 2))
    assert warnings_for(["twitch_time_scale", "twitch_amplitude_scale"], whole, [20, 100]) == []


def _eq41(c, t):
    return c["twitch_a1"] * np.exp(-t / c["twitch_tau1"]) - c["twitch_a2"] * np.exp(-t / c["twitch_tau2"])


def test_the_physiologists_description_of_the_thesis_twitch():
    from musclepipe.studies.sensitivity.twitch import describe

    d, c = describe(), resolve()
    assert d["peak_g"] == 48144.0 - 45845.0 and d["time_to_peak_s"] == 0.0  # no rise: it starts at its peak
    assert _eq41(c, d["half_relaxation_s"]) == pytest.approx(d["peak_g"] / 2, rel=1e-9)
    t = np.linspace(0, d["half_relaxation_s"], 10_001)
    assert (_eq41(c, t[:-1]) > d["peak_g"] / 2).all()  # the first time it is at half
    assert d["zero_crossing_s"] == pytest.approx(math.log(48144 / 45845) / (1 / 0.0326 - 1 / 0.034), rel=1e-9)


def test_a_rising_twitch_is_described_by_its_own_peak():
    from musclepipe.studies.sensitivity.twitch import describe

    c = {"twitch_a1": 1.0, "twitch_tau1": 0.05, "twitch_a2": 1.0, "twitch_tau2": 0.01}
    d = describe(c)
    t = np.linspace(0, 0.5, 500_001)
    h = _eq41(c, t)
    assert d["time_to_peak_s"] == pytest.approx(t[np.argmax(h)], abs=2e-6)
    assert d["peak_g"] == pytest.approx(h.max(), rel=1e-9)
    after = t[(t > d["time_to_peak_s"]) & (h <= d["peak_g"] / 2)][0]
    assert d["half_relaxation_s"] == pytest.approx(after - d["time_to_peak_s"], abs=2e-6)


@pytest.mark.parametrize("s, k", [(0.8, 1.2), (1.0, 1.0), (1.37, 0.55)])
def test_factors_and_description_convert_both_ways(s, k):
    from musclepipe.studies.sensitivity.twitch import describe, factors_from

    d = describe(resolve({"twitch_time_scale": s, "twitch_amplitude_scale": k}))
    base = describe()
    assert d["peak_g"] == pytest.approx(k * base["peak_g"], rel=1e-12)
    assert d["half_relaxation_s"] == pytest.approx(s * base["half_relaxation_s"], rel=1e-9)
    back = factors_from(d["peak_g"], d["half_relaxation_s"])
    assert back["twitch_time_scale"] == pytest.approx(s, rel=1e-9)
    assert back["twitch_amplitude_scale"] == pytest.approx(k, rel=1e-12)
    with pytest.raises(mp.InputError, match="peaks at t = 0"):
        factors_from(d["peak_g"], d["half_relaxation_s"], time_to_peak_s=0.02)


def test_the_factors_in_a_sweep_config_and_in_set():
    from typer.testing import CliRunner

    from musclepipe.cli.main import app
    from musclepipe.pipeline.config import config_from_dict
    from musclepipe.pipeline.expand import expand

    cfg = config_from_dict({"sweep": {"name": "t", "models": 1, "frequencies": 100,
                                      "set": {"twitch_time_scale": [0.9, 1.0, 1.1], "twitch_amplitude_scale": 1.2}}})
    runs = expand(cfg)
    assert len(runs) == 3 and len({r.run_id for r in runs}) == 3
    assert [r.config["parameters"]["twitch_tau1"] for r in runs] == [0.0326 * 0.9, 0.0326, 0.0326 * 1.1]
    assert all(r.config["parameters"]["twitch_a2"] == 45845.0 * 1.2 for r in runs)
    with pytest.raises(mp.InputError, match="twitch_amplitude_scale"):
        config_from_dict({"sweep": {"name": "t", "models": 1, "frequencies": 100, "set": {"twitch_amplitude_scale": -1}}})
    r = CliRunner().invoke(app, ["run", "-m", "1", "-f", "100", "-s", "twitch_time_scale=0", "-o", "x.parquet"])
    assert r.exit_code == 2 and "twitch_time_scale='0' must be > 0" in r.stderr, r.output
