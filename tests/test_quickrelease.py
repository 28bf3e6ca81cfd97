"""Quick-release analysis (Model 9, §2.3, §4.3.9, §5.9; docs/spec.md §8): :mod:`musclepipe.analysis.quickrelease`.

What must hold:

* the thesis's eleven method variants are all computed on every frequency, and miss the
  implemented fv by >= 15 % rms, as the thesis found;
* they are scored on each frequency's own fv table (``table_vmax``: where that table reaches
  zero), never on its extrapolation; the earlier 44 cm/s scaling is kept beside, with the points it
  read past the table's end counted;
* the derivative method is -min(np.gradient(total length)) after the release;
* the fits recover known slopes; Fmax is computed (Table 5.5), not hard-coded;
* the report files are written with the required columns, the thesis methods' table without the
  round trip (tests/test_quickrelease_roundtrip.py), and the notes say what each method is given;
* configs/quick-release.toml holds the wide protocol's hold length that Brent's method finds.

The runs come from the session's swept dataset (``source``, tests/conftest.py).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from musclepipe.analysis import quickrelease as qr
from musclepipe.numerics.quantities import ending_point
from musclepipe.numerics.solve import simulate

TARGET = 0.05
FREQS = qr.THESIS_FREQUENCIES_HZ
TABLE_55 = {100: 7.77, 80: 6.08, 60: 3.69, 40: 1.38, 20: 0.18}


@pytest.fixture(scope="module")
def table(source) -> pd.DataFrame:
    return qr.quick_release_table(source)


@pytest.mark.slow
def test_thesis_methods_computed_and_far_off(table, table_row):
    assert set(table.method) == set(qr.THESIS_METHODS) and len(qr.THESIS_METHODS) == 11
    assert len(table) == 11 * len(FREQS)
    assert (table.n_points == len(qr.LOAD_FRACTIONS)).all()  # every fit converged on every load
    assert table.fv_rms_error.notna().all()
    assert table.fv_rms_error.min() >= 0.15
    # the derivative method reads Body3's recoil: faster than the CE can ever shorten (Vmax)
    assert table_row(table, "derivative", 100).v_max_cm_s > 44.0


#: Where each thesis fv table reaches zero (§4.3.2.2: Vmax = 44 cm/s at 100 Hz; the lower
#: frequencies' tables end earlier), read off the tables as printed.
V0_THESIS = {100: 44.0, 80: 38.5, 60: 33.0, 40: 27.5, 20: 22.0}


def test_table_vmax():
    from musclepipe.model.relations import Relations

    for f, v0 in V0_THESIS.items():
        assert qr.table_vmax(f) == v0
    fl = ((0.5, 1.5), (1.0, 1.0))
    crossing = Relations(fv={50: ((-10.0, 0.0, 10.0, 20.0), (1.2, 1.0, 0.5, -0.5))}, fl={50: fl})
    assert qr.table_vmax(50, crossing) == pytest.approx(15.0)  # between the nodes, linearly
    never = Relations(fv={50: ((-10.0, 0.0, 10.0), (1.2, 1.0, 0.5))}, fl={50: fl})
    assert qr.table_vmax(50, never) == 10.0  # stops at the last node, never on the extrapolation


@pytest.mark.slow
def test_thesis_methods_scored_on_their_own_table(table, source, table_row):
    """F/Fmax against fv_f(V0(f) v/Vmax)/fv_f(0), recomputed here with np.interp on the printed
    table; no point is read past the table; the 44 cm/s scaling reads the 20 Hz table past 22
    cm/s (negative there) for every point with v/Vmax > 1/2."""
    from musclepipe.model.relations import FV_FACTOR, FV_VELOCITY_CM_S

    pts = qr.thesis_points(qr.thesis_runs(source))
    for (m, f), g in pts.groupby(["method", "frequency_hz"]):
        x, y = np.array(FV_VELOCITY_CM_S[f]), np.array(FV_FACTOR[f])
        v = g.v_norm.to_numpy() * V0_THESIS[f]
        assert (v <= x[-1] + 1e-12).all() and (v >= x[0]).all()
        expected = np.sqrt(np.mean((g.f_norm.to_numpy() - np.interp(v, x, y) / np.interp(0.0, x, y)) ** 2))
        r = table_row(table, m, f)
        assert r.fv_rms_error == pytest.approx(expected, rel=1e-12)
        assert r.vmax_table_cm_s == V0_THESIS[f]
        assert r.n_beyond_table_vmax44 == int((g.v_norm.to_numpy() * 44.0 > V0_THESIS[f]).sum())
    at20 = pts[pts.frequency_hz == 20]
    assert (at20[at20.v_norm > 0.5].fv_norm_at_v44 < 0).all() and (at20.v_norm > 0.5).any()
    assert table[table.frequency_hz == 100].n_beyond_table_vmax44.sum() == 0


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


@pytest.mark.slow
def test_fmax_is_computed_and_matches_table_5_5(table, source, table_row):
    for f, ref in TABLE_55.items():
        got = qr.fmax(source, f)
        assert abs(got - ref) <= max(0.005 * ref, 0.005), (f, got, ref)
        assert table_row(table, "upper-poly3", f).fmax_N == pytest.approx(got)


@pytest.mark.slow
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


def test_diagnosis_numbers(source):
    d = qr.diagnosis(source).set_index("frequency_hz")
    assert d.loc[100, "ce_ratio_release"] == pytest.approx(0.7426, abs=2e-3)  # on the ascending limb
    assert d.loc[100, "fl_release_rel_peak"] < 0.6
    assert np.allclose(d["pe_share_of_tendon_force"], -2 * 196.0 / 1500.0, atol=1e-3)
    assert (d["damper_share_of_ce_force_50ms"] > 0.3).all()
    assert (d["vf_first_middle_cm_s"] < 0.2 * d["v_first_middle_cm_s"]).all()  # the 50 ms filter lags
    assert (d["tendon_share_of_first_swing"] > 0.6).all()


@pytest.mark.slow
def test_write_report(tmp_path, table, source, table_row):
    """The CSVs hold the table and the diagnosis (to the 10 digits written); the notes quote the
    thesis methods' errors and say what each method is given."""
    paths = qr.write_report(tmp_path, source)
    csv = pd.read_csv(paths["csv"])
    assert list(csv.columns) == list(qr.COLUMNS)
    pd.testing.assert_frame_equal(csv, table, check_dtype=False, check_exact=False, rtol=1e-9, atol=0)
    pd.testing.assert_frame_equal(pd.read_csv(paths["diagnosis"]), qr.diagnosis(source), check_dtype=False,
                                  check_exact=False, rtol=1e-9, atol=0)
    assert set(csv.method) == set(qr.THESIS_METHODS)  # the round trip is not a method
    text = paths["notes"].read_text()
    assert "**Diagnosis.**" in text and "nan" not in text.replace("nanometre", "")
    for m in qr.THESIS_METHODS:
        cells = " | ".join(f"{100 * table_row(table, m, f).fv_rms_error:.1f} %" for f in FREQS)
        assert f"| {m} | {cells} |" in text
    assert "## What each method is given" in text
    for name, given in qr.GIVEN.items():
        assert f"* **{name}**: {given}." in text
    assert "musclepipe identify" in qr.diagnosis_paragraph(table, src=source)
