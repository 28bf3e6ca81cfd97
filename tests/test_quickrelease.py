"""Quick-release analysis (Model 9, §2.3, §4.3.9, §5.9; SPEC §8): :mod:`musclepipe.analysis.quickrelease`.

What must hold:

* our inversion recovers the implemented fv to <= 5 % rms (of fv(0)) at every frequency, on the
  thesis protocol and on our wide protocol, both per sample and over velocity bins;
* the velocity range it reports is the one the runs really explore (the simulator's own filtered
  CE velocity over the same samples), non-trivial on the thesis protocol and >= 50 cm/s wide on
  ours;
* the reconstruction matches the simulator's hidden signals (tendon force, CE length, velocity,
  filtered velocity, CE force) although it only sees time, total length and the force record;
* the thesis's eleven method variants are all computed on every frequency, and are far worse
  (>= 15 % rms, >= 20x ours), as the thesis found;
* the derivative method is -min(np.gradient(total length)) after the release;
* the fits recover known slopes; Fmax is computed (Table 5.5), not hard-coded;
* each piece of model knowledge matters (ablations are >= 10x worse than the full inversion);
* the report files are written with the required columns;
* configs/quick-release.toml holds the wide protocol's hold length that Brent's method finds.

The runs come from the session's swept dataset (``source``, tests/conftest.py).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from musclepipe.analysis import quickrelease as qr
from musclepipe.model.relations import fv
from musclepipe.numerics.quantities import ending_point
from musclepipe.numerics.solve import simulate

TARGET = 0.05
FREQS = qr.THESIS_FREQUENCIES_HZ
TABLE_55 = {100: 7.77, 80: 6.08, 60: 3.69, 40: 1.38, 20: 0.18}


@pytest.fixture(scope="module")
def table(source) -> pd.DataFrame:
    return qr.quick_release_table(source)


def _row(table, method, f):
    r = table[(table.method == method) & (table.frequency_hz == f)]
    assert len(r) == 1, (method, f)
    return r.iloc[0]


@pytest.mark.parametrize("method", qr.OURS_METHODS)
@pytest.mark.parametrize("f", FREQS)
def test_ours_recovers_fv_within_target(table, method, f):
    r = _row(table, method, f)
    assert r.n_points > 1000
    assert r.fv_rms_error <= TARGET, r.fv_rms_error
    assert r.fv_rms_error_binned <= TARGET, r.fv_rms_error_binned


def test_reported_velocity_range_is_real(table, source):
    """The range is the simulator's own filtered CE velocity over the used samples, not an artefact."""
    for protocol, method in (("thesis", "ours-thesis-protocol"), ("wide", "ours-wide-protocol")):
        runs = qr.thesis_runs(source) if protocol == "thesis" else qr.wide_protocol(source)
        for f in FREQS:
            true_v = []
            for run in (x for x in runs if x.frequency == f):
                rec = qr.reconstruct_run(run)
                k = qr.release_index(run.frame)
                true_v.append(run.frame["ce_velocity_filtered_cm_s"].to_numpy()[k:][rec["used"].to_numpy()])
            true_v = np.concatenate(true_v)
            r = _row(table, method, f)
            assert abs(r.v_min_cm_s - true_v.min()) < 0.05
            assert abs(r.v_max_cm_s - true_v.max()) < 0.05
            assert r.v_range_cm_s == pytest.approx(r.v_max_cm_s - r.v_min_cm_s)
    # the thesis protocol explores a real but small range; ours a wide one, both directions
    assert _row(table, "ours-thesis-protocol", 100).v_max_cm_s > 5.0
    assert _row(table, "ours-thesis-protocol", 20).v_max_cm_s > 0.2
    for f in FREQS:
        r = _row(table, "ours-wide-protocol", f)
        assert r.v_min_cm_s < -25.0 and r.v_max_cm_s > 25.0, (f, r.v_min_cm_s, r.v_max_cm_s)
        assert r.v_range_cm_s >= 5 * _row(table, "ours-thesis-protocol", f).v_range_cm_s


def test_thesis_protocol_is_capped_by_the_damper(table, source):
    for f in FREQS:
        cap = qr.damper_cap(source, f)
        vmax = _row(table, "ours-thesis-protocol", f).v_max_cm_s
        assert 0.8 * cap < vmax < 1.05 * cap, (f, cap, vmax)


#: Largest reconstruction errors allowed on the used samples of every run (measured maxima over
#: all 95 runs: 5e-6 N, 6e-6 mm, 0.075 cm/s, 0.022 cm/s, 0.3 % of the peak drive -- the residue
#: of the CE force's jump at each stimulus, which 1e-4 s samples cannot resolve).
HIDDEN_TOL = {"se_force_N": 1e-4, "ce_length_mm": 1e-4, "ce_velocity_cm_s": 0.15, "ce_velocity_filtered_cm_s": 0.05}
FCE_TOL = 0.01  # fraction of the peak drive gain*h(0)*max fl


@pytest.mark.parametrize("protocol", ["thesis", "wide"])
def test_reconstruction_matches_hidden_signals(protocol, source):
    """Only time, total length and the force record go in; the simulator's internals come out."""
    runs = qr.thesis_runs(source) if protocol == "thesis" else qr.wide_protocol(source)
    for run in runs:
        f = run.frequency
        obs = qr.observed_signals(run.frame, run.load)
        assert list(obs.columns) == ["time_s", "total_length_mm", "force_N"]
        k = qr.release_index(run.frame)
        assert np.all(obs["force_N"].to_numpy()[k:] == run.load)  # no hidden tendon force after release
        params = run.frame.attrs["musclepipe"]["parameters"]
        rec = qr.reconstruct(obs, f, run.load, params)
        truth = run.frame.iloc[k:]
        u = rec["used"].to_numpy()
        assert u.sum() > 100
        for col, t in HIDDEN_TOL.items():
            err = np.max(np.abs(rec[col].to_numpy()[u] - truth[col].to_numpy()[u]))
            assert err < t, (f, run.load, col, err)
        peak = params["newtons_per_gram"] * qr.twitch_g(params, np.array(0.0)) * max(qr.FL_FACTOR[f])
        err = np.max(np.abs(rec["ce_force_N"].to_numpy()[u] - truth["ce_force_N"].to_numpy()[u]))
        assert err < FCE_TOL * peak, (f, run.load, err, peak)
        e = (rec["fv_estimate"].to_numpy()[u] - truth["fv_factor"].to_numpy()[u]) / fv(f, 0.0)
        assert np.sqrt(np.mean(e * e)) < 0.01, (f, run.load)


def test_thesis_methods_computed_and_much_worse(table):
    th = table[table.method.isin(qr.THESIS_METHODS)]
    assert set(th.method) == set(qr.THESIS_METHODS) and len(qr.THESIS_METHODS) == 11
    assert len(th) == 11 * len(FREQS)
    assert (th.n_points == len(qr.LOAD_FRACTIONS)).all()  # every fit converged on every load
    assert th.fv_rms_error.notna().all()
    worst_ours = table[table.method.isin(qr.OURS_METHODS)].fv_rms_error.max()
    assert th.fv_rms_error.min() >= 0.15
    assert th.fv_rms_error.min() >= 20 * worst_ours
    # the derivative method reads Body3's recoil: faster than the CE can ever shorten (Vmax)
    assert _row(table, "derivative", 100).v_max_cm_s > 44.0


def test_derivative_method_is_min_gradient(source):
    for run in qr.thesis_runs(source)[::5]:
        t = run.frame["time_s"].to_numpy()
        x = run.frame["total_length_mm"].to_numpy()
        g = np.gradient(x, t)
        expected = -g[t >= run.frame.attrs["musclepipe"]["parameters"]["release_time"] - 1e-9].min() / 10.0
        assert qr.derivative_velocity(run.frame) == pytest.approx(expected, rel=1e-9, abs=1e-12)
        assert qr.thesis_method_velocities(run)["derivative"] == pytest.approx(expected, rel=1e-9)


def test_fits_recover_known_slopes():
    tp = np.array([1.0, 1.044, 1.088, 1.132])
    for form, fn, slope in (
        ("exp1", lambda t: 40.0 * np.exp(-0.5 * (t - 1.0)), -20.0),
        ("exp", lambda t: 10.0 * np.exp(-20.0 * (t - 1.0)) + 38.0, -200.0),
        ("poly3", lambda t: 50.0 - 30.0 * (t - 1) + 5 * (t - 1) ** 2 + 2 * (t - 1) ** 3, -30.0),
        ("exp2", lambda t: 30.0 * np.exp(-1.0 * (t - 1.0)) + 15.0 * np.exp(-30.0 * (t - 1.0)), -480.0),
        ("power", lambda t: 50.0 * t ** -0.2, -10.0),
    ):
        assert qr.fit_slope(tp, fn(tp), form) == pytest.approx(slope, rel=1e-3), form


def test_upper_and_middle_points(source):
    run = qr.thesis_runs(source)[0]  # 100 Hz, 0.05 Fmax
    t = run.frame["time_s"].to_numpy()
    x = run.frame["total_length_mm"].to_numpy()
    k = qr.release_index(run.frame)
    tu, xu = qr.upper_points(t, x, k)
    tm, xm = qr.middle_points(t, x, k)
    assert len(tu) == len(tm) == 4
    assert tu[0] == pytest.approx(1.0) and xu[0] == pytest.approx(50.0)
    e = qr.extremes(t, x, k)
    assert all(x[e[j]] > x[e[j + 1]] for j in range(0, 6, 2))  # alternating max, min
    assert tm[0] == pytest.approx(0.5 * (t[e[0]] + t[e[1]])) and xm[0] == pytest.approx(0.5 * (x[e[0]] + x[e[1]]))
    period = np.mean(np.diff(tu))
    assert 0.040 < period < 0.048  # §5.9: 0.044 s at 100 Hz


def test_fmax_is_computed_and_matches_table_5_5(table, source):
    for f, ref in TABLE_55.items():
        got = qr.fmax(source, f)
        assert abs(got - ref) <= max(0.005 * ref, 0.005), (f, got, ref)
        assert _row(table, "upper-poly3", f).fmax_N == pytest.approx(got)


def test_wide_protocol_holds_the_ce_at_lo(source):
    """The config's hold length is Brent's root (to 1 um, rounded to 1 nm) of ending point = Lo on
    hold-only runs, found again here with the simulator; the wide runs hold the CE at Lo."""
    from scipy.optimize import brentq

    lo = 0.040
    for f in FREQS:
        found = brentq(lambda ce0: ending_point(simulate(9, f, 0.0, 1.0, {"ce_initial_length": ce0})) * 1e-3 - lo,
                       lo, lo + 0.04, xtol=1e-6)
        assert qr.optimal_hold_length(source, f) == round(found, 9)
        wide = [r for r in qr.wide_protocol(source) if r.frequency == f]
        assert len(wide) == len(qr.WIDE_U_M_S) and all(r.overrides == (("ce_initial_length", round(found, 9)),)
                                                      for r in wide)
        assert abs(ending_point(qr.runs._run(source, f, 0.0, wide[0].overrides)) - 40.0) < 0.01


def test_each_piece_of_model_knowledge_matters(table):
    ours = _row(table, "ours-thesis-protocol", 100).fv_rms_error
    for name in qr.ABLATIONS:
        err = _row(table, f"ablation-{name}-thesis-protocol", 100).fv_rms_error
        assert err >= 10 * ours and err > 0.1, (name, err)


def test_diagnosis_numbers(source):
    d = qr.diagnosis(source).set_index("frequency_hz")
    assert d.loc[100, "ce_ratio_release"] == pytest.approx(0.7426, abs=2e-3)  # on the ascending limb
    assert d.loc[100, "fl_release_rel_peak"] < 0.6
    assert np.allclose(d["pe_share_of_tendon_force"], -2 * 196.0 / 1500.0, atol=1e-3)
    assert (d["damper_share_of_ce_force_50ms"] > 0.3).all()
    assert (d["vf_first_middle_cm_s"] < 0.2 * d["v_first_middle_cm_s"]).all()  # the 50 ms filter lags
    assert (d["tendon_share_of_first_swing"] > 0.6).all()


def test_write_report(tmp_path, table, source):
    """The CSVs hold the table and the diagnosis (to the 10 digits written); the notes quote our
    per-frequency errors."""
    paths = qr.write_report(tmp_path, source)
    csv = pd.read_csv(paths["csv"])
    assert list(csv.columns) == list(qr.COLUMNS)
    pd.testing.assert_frame_equal(csv, table, check_dtype=False, check_exact=False, rtol=1e-9, atol=0)
    pd.testing.assert_frame_equal(pd.read_csv(paths["diagnosis"]), qr.diagnosis(source), check_dtype=False,
                                  check_exact=False, rtol=1e-9, atol=0)
    assert {"ours-thesis-protocol", "ours-wide-protocol"} <= set(csv.method)
    non_thesis = set(csv.method) - set(qr.THESIS_METHODS)
    assert all(m.startswith(("ours", "ablation-")) for m in non_thesis)
    text = paths["notes"].read_text()
    assert "**Diagnosis.**" in text and "nan" not in text.replace("nanometre", "")
    for r in table[table.method.isin(qr.OURS_METHODS)].itertuples():
        assert f"| {r.method} | {r.frequency_hz} | {r.n_points} |" in text
        assert f"| {100 * r.fv_rms_error:.3f} % | {100 * r.fv_rms_error_binned:.3f} % |" in text
