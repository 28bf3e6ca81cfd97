"""The simulator's quick-release round trip (Model 9, §2.3, §4.3.9, §5.9; docs/spec.md §8): a test of our code.

``musclepipe.analysis.quickrelease.reconstruct`` inverts the documented model exactly: it is handed
every true parameter of the run, the fl table, the twitch law, the stimulus times and the 500-tap
filter, and differentiates noise-free samples on the solver's grid.  It is not a method of
measuring fv (``musclepipe identify`` is); what it tests is that the simulator's signals are
those of the documented equations:

* the inversion recovers the implemented fv to <= 5 % rms (of fv(0)) at every frequency, on the
  thesis protocol and on the wide protocol, per sample and over velocity bins;
* the velocity range it reports is the one the runs explore (the simulator's own filtered CE
  velocity over the same samples), capped by the damper on the thesis protocol;
* the reconstruction matches the simulator's hidden signals (tendon force, CE length, velocity,
  filtered velocity, CE force) although it only sees time, total length and the force record;
* each piece of model knowledge matters (ablations are >= 10x worse), and a parameter told 5 %
  wrong or 1 nm of length noise breaks it: a round trip, not a measurement.

The runs come from the session's swept dataset (``source``, tests/conftest.py).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from musclepipe.analysis import quickrelease as qr
from musclepipe.model.relations import fv

TARGET = 0.05
FREQS = qr.THESIS_FREQUENCIES_HZ


@pytest.fixture(scope="module")
def trip(source) -> pd.DataFrame:
    return qr.roundtrip_table(source)


@pytest.mark.parametrize("method", qr.ROUNDTRIP_METHODS)
@pytest.mark.parametrize("f", FREQS)
def test_roundtrip_recovers_fv_within_target(trip, method, f, table_row):
    r = table_row(trip, method, f)
    assert r.n_points > 1000
    assert r.fv_rms_error <= TARGET, r.fv_rms_error
    assert r.fv_rms_error_binned <= TARGET, r.fv_rms_error_binned


def test_reported_velocity_range_is_real(trip, source, table_row):
    """The range is the simulator's own filtered CE velocity over the used samples, not an artefact."""
    for protocol, method in (("thesis", "roundtrip-thesis-protocol"), ("wide", "roundtrip-wide-protocol")):
        runs = qr.thesis_runs(source) if protocol == "thesis" else qr.wide_protocol(source)
        for f in FREQS:
            true_v = []
            for run in (x for x in runs if x.frequency == f):
                rec = qr.reconstruct_run(run)
                k = qr.release_index(run.frame)
                true_v.append(run.frame["ce_velocity_filtered_cm_s"].to_numpy()[k:][rec["used"].to_numpy()])
            true_v = np.concatenate(true_v)
            r = table_row(trip, method, f)
            assert abs(r.v_min_cm_s - true_v.min()) < 0.05
            assert abs(r.v_max_cm_s - true_v.max()) < 0.05
            assert r.v_range_cm_s == pytest.approx(r.v_max_cm_s - r.v_min_cm_s)
    # the thesis protocol explores a real but small range; ours a wide one, both directions
    assert table_row(trip, "roundtrip-thesis-protocol", 100).v_max_cm_s > 5.0
    assert table_row(trip, "roundtrip-thesis-protocol", 20).v_max_cm_s > 0.2
    for f in FREQS:
        r = table_row(trip, "roundtrip-wide-protocol", f)
        assert r.v_min_cm_s < -25.0 and r.v_max_cm_s > 25.0, (f, r.v_min_cm_s, r.v_max_cm_s)
        assert r.v_range_cm_s >= 5 * table_row(trip, "roundtrip-thesis-protocol", f).v_range_cm_s


def test_thesis_protocol_is_capped_by_the_damper(trip, source, table_row):
    for f in FREQS:
        cap = qr.damper_cap(source, f)
        vmax = table_row(trip, "roundtrip-thesis-protocol", f).v_max_cm_s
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


def test_each_piece_of_model_knowledge_matters(trip, table_row):
    ours = table_row(trip, "roundtrip-thesis-protocol", 100).fv_rms_error
    for name in qr.ABLATIONS:
        err = table_row(trip, f"ablation-{name}-thesis-protocol", 100).fv_rms_error
        assert err >= 10 * ours and err > 0.1, (name, err)


def test_roundtrip_breaks_when_told_a_wrong_parameter_or_given_noise(source):
    """What makes it a round trip: a tendon stiffness told 5 % high, or 1 nm of length noise,
    and the inversion misses fv by more than the target on both protocols."""
    s = qr.sensitivity(source, frequencies=(100,)).set_index(["protocol", "perturbation"]).fv_rms_error
    for protocol in ("thesis", "wide"):
        assert s.loc[(protocol, "se_stiffness +5 %")] > TARGET
        assert s.loc[(protocol, "length noise 1 nm")] > TARGET


@pytest.mark.slow
def test_roundtrip_csv(tmp_path, trip, source):
    """write_report puts the round trip in its own CSV, apart from the thesis methods' table."""
    paths = qr.write_report(tmp_path, source)
    csv = pd.read_csv(paths["roundtrip"])
    assert list(csv.columns) == list(qr.ROUNDTRIP_COLUMNS)
    pd.testing.assert_frame_equal(csv, trip, check_dtype=False, check_exact=False, rtol=1e-9, atol=0)
    assert not set(pd.read_csv(paths["csv"]).method) & set(csv.method)
    text = paths["notes"].read_text()
    for r in trip[trip.method.isin(qr.ROUNDTRIP_METHODS)].itertuples():
        assert f"| {r.method} | {r.frequency_hz} | {r.n_points} |" in text
        assert f"| {100 * r.fv_rms_error:.3f} % | {100 * r.fv_rms_error_binned:.3f} % |" in text
