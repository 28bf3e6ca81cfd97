"""The per-run summary row (musclepipe.numerics.summary): each quantity against a
fact that does not come from the summary itself -- the thesis, the model's geometry and time
constants, the stimulus train, the energy balance, the quick-release analysis's own functions."""

import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import musclepipe as mp
from musclepipe.analysis import quickrelease as qr
from musclepipe.numerics import summary as S

THESIS_K_SE, THESIS_K_PE = 1500.0, 196.0  # N/m (docs/spec.md §1)
ANALYSIS_COLUMNS = ["time_s", "se_force_N", "ce_length_mm"]  # what `analyze` reads today


def _summary(run, *args, **kw):
    return S.summarize(run(*args, **kw))


def _same(a, b):
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def test_row_has_the_declared_columns_in_order_with_the_run_config(run):
    row = _summary(run, 4, 60, 5.0, None, (("se_stiffness", 3000.0), ("pe_damping", 49.0)))
    # pe_damping = 49 is the thesis's value: not a changed parameter
    assert list(row) == [c.name for c in S.CONFIG_COLUMNS] + ["se_stiffness"] + [c.name for c in S.RESULT_COLUMNS]
    assert row["run_id"] is None  # the pipeline's slot
    assert (row["model"], row["frequency_hz"], row["load_N"], row["duration_s"]) == (4, 60, 5.0, 2.0)
    assert row["protocol"] == "free" and row["se_stiffness"] == 3000.0
    assert row["substeps"] == mp.auto_substeps(mp.resolve({"se_stiffness": 3000.0}))
    assert _summary(run, 9, 100, 1.0)["protocol"] == "held-then-free"
    assert _summary(run, 1, 100, twitch=True)["protocol"] == "fixed+single-twitch"
    assert not set(_summary(run, 1, 100)) & set(mp.model.parameters.BY_NAME)  # thesis run: no parameter columns


@pytest.mark.parametrize("args", [(1, 100), (5, 80), (4, 40, 5.0), (9, 60, 2.0), (7, 40, 10.0)])
def test_points_are_the_thesis_functions(run, args):
    row = _summary(run, *args)
    assert row["saturation_point_N"] == mp.saturation_point(run(*args))
    assert row["ending_point_mm"] == mp.ending_point(run(*args))
    assert row["points_reason"] is None


def test_isometric_lengths_follow_the_geometry(run):
    """Model 1: Ground2 stays at 50 mm, and the two tendons' stretches (F/k) and the CE fill the
    40 mm between their rest lengths (docs/spec.md §1)."""
    df = run(1, 100)
    row = S.summarize(df)
    assert row["final_total_length_mm"] == 50.0
    k = THESIS_K_SE / 1e3  # N/mm
    tendons = (df.se_force_N.iloc[-1] + df.se_left_force_N.iloc[-1]) / k
    assert abs(row["final_ce_length_mm"] - (40.0 - tendons)) < 1e-9
    assert abs(row["final_ce_length_mm"] - row["ending_point_mm"]) < 0.5  # within the ripple


def test_peak_se_force(run):
    for args in [(1, 100), (1, 20), (4, 100, 5.0), (9, 100, 2.0)]:
        row = _summary(run, *args)
        assert row["peak_se_force_N"] >= row["saturation_point_N"]
    # a single twitch peaks far below the tetanus it sums into (Model 1, 100 Hz)
    assert _summary(run, 1, 100, twitch=True)["peak_se_force_N"] < 0.3 * _summary(run, 1, 100)["saturation_point_N"]


@pytest.mark.parametrize("frequency", [100, 20])
@pytest.mark.parametrize("damping", [24.5, 49.0, 98.0])
def test_buildup_is_the_first_order_lag_of_the_isometric_muscle(run, frequency, damping):
    """Model 1 builds up like a first-order lag with tau = b / (k_SE/2 + k_PE): 90 % at tau ln 10,
    at every frequency (the instantaneous force would reach 90 % on the first 20 Hz twitch)."""
    row = _summary(run, 1, frequency, 0.0, 2.0, (("pe_damping", damping),))
    tau = damping / (THESIS_K_SE / 2 + THESIS_K_PE)
    assert abs(row["buildup_time_s"] / (tau * math.log(10.0)) - 1.0) < 0.07


@pytest.mark.parametrize("frequency", mp.FREQUENCIES_HZ)
def test_buildup_is_the_sliding_mid_ripple_of_one_period(run, frequency):
    """The same as the claims' reading (numpy sliding windows of one period over the whole run)."""
    df = run(1, frequency)
    x = df.se_force_N.to_numpy()
    n = int(round(1.0 / frequency / 1e-4))
    w = np.lib.stride_tricks.sliding_window_view(x, n)
    mid = 0.5 * (w.max(axis=1) + w.min(axis=1))
    k = int(np.argmax(mid >= 0.9 * mp.saturation_point(df))) + n - 1
    assert S.summarize(df)["buildup_time_s"] == df.time_s.iloc[k]


@pytest.mark.parametrize("n", [1, 2, 7, 100, 500])
def test_trailing_extremes_are_scipys_full_window_filters(n):
    """The same numbers as scipy.ndimage's filters on every full trailing window, on lengths
    that are and are not multiples of the window, with ties and a ramp."""
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    rng = np.random.default_rng(n)
    for x in (rng.normal(size=1024 + n), np.round(rng.normal(size=3 * n + 1), 1), np.arange(n + 5.0)[::-1]):
        hi, lo = S.trailing_extremes(x, n)
        o = (n - 1) // 2
        assert np.array_equal(hi, maximum_filter1d(x, n, origin=o)[n - 1:])
        assert np.array_equal(lo, minimum_filter1d(x, n, origin=o)[n - 1:])
    # along the last axis of a 2-D array (many runs at once, as summarize_runs reads them): each
    # row's windows alone
    rows = np.stack([rng.normal(size=3 * n + 1), np.arange(3 * n + 1.0)[::-1], np.full(3 * n + 1, -1e300)])
    hi, lo = S.trailing_extremes(rows, n)
    for r, h, l in zip(rows, hi, lo):
        assert np.array_equal(h, maximum_filter1d(r, n, origin=(n - 1) // 2)[n - 1:])
        assert np.array_equal(l, minimum_filter1d(r, n, origin=(n - 1) // 2)[n - 1:])
    with pytest.raises(ValueError):
        S.trailing_extremes(np.zeros(3), 4)


def test_buildup_is_nan_for_a_twitch_and_an_unreached_level(run):
    assert math.isnan(_summary(run, 1, 100, twitch=True)["buildup_time_s"])
    assert math.isnan(_summary(run, 2, 100, 0.0)["buildup_time_s"])  # free and unloaded: saturation <= 0


def test_peak_shortening_velocity_is_the_thesis_vmax(run):
    """§4.3.2.2 ii: Model 2 at 100 Hz with no load reaches a CE velocity of 44.2 cm/s."""
    assert abs(_summary(run, 2, 100, 0.0)["peak_ce_shortening_velocity_cm_s"] - 44.2) < 0.3


@pytest.mark.parametrize("frequency", mp.FREQUENCIES_HZ)
@pytest.mark.parametrize("duration", [1.0, 0.55, 0.333])
def test_stimulus_count_is_the_tetanus_train(run, frequency, duration):
    """One stimulus at t = 0, then one per period (docs/spec.md §2): 1 + floor(f T)."""
    assert _summary(run, 1, frequency, 0.0, duration)["stimulus_count"] == 1 + math.floor(frequency * duration + 1e-9)


def test_stimulus_count_of_a_twitch_is_one(run):
    assert _summary(run, 1, 100, twitch=True)["stimulus_count"] == 1


ENERGY_CASES = [(1, 100, 0.0, ()), (1, 20, 0.0, (("pe_damping", 0.0),)), (2, 100, 1.0, ()), (4, 60, 5.0, ()),
                (5, 100, 0.0, ()), (7, 40, 10.0, ()), (8, 100, 0.0, ()), (9, 60, 2.0, ()), (9, 100, 20.0, ())]


@pytest.mark.parametrize("model,frequency,load,overrides", ENERGY_CASES)
def test_energy_residual_is_small_and_stands_for_the_run(run, model, frequency, load, overrides):
    """Small, and no sample's residual is much above the last one's (it accumulates), so the last
    sample speaks for the run."""
    df = run(model, frequency, load, None, overrides)
    assert S.summarize(df)["energy_residual"] < 1e-5
    res = np.abs(df.work_ce_J + df.work_load_J - df.stored_energy_change_J - df.dissipated_J).to_numpy()
    assert res.max() <= 2.5 * res[-1]


def test_energy_residual_grows_with_a_corrupted_column(run):
    df = run(1, 100)
    clean = S.summarize(df)["energy_residual"]
    assert S.summarize(df.assign(dissipated_J=0.0))["energy_residual"] > 0.1
    slightly = S.summarize(df.assign(stored_energy_change_J=df.stored_energy_change_J * 1.001))["energy_residual"]
    assert slightly > 100 * clean


def test_ia_only_for_the_reflex_models(run):
    """§5.7-5.8 (docs/spec.md §9): Model 7 at ef = 5 N has no Ia feedback at 100 Hz and some at 20 Hz;
    Model 8 at 100 Hz, 0 N has none; without gains there is none; no reflex, no Ia (NaN)."""
    quiet, active = _summary(run, 7, 100, 5.0), _summary(run, 7, 20, 5.0)
    assert quiet["ia_mean_hz"] == 0.0 and quiet["ia_max_hz"] == 0.0
    assert 0.0 < active["ia_mean_hz"] < active["ia_max_hz"]
    assert _summary(run, 8, 100, 0.0)["ia_max_hz"] == 0.0
    no_gain = _summary(run, 7, 40, 10.0, None, (("reflex_velocity_gain", 0.0), ("reflex_length_gain", 0.0)))
    assert no_gain["ia_max_hz"] == 0.0 and _summary(run, 7, 40, 10.0)["ia_max_hz"] > 10.0
    for model in (4, 6, 9):
        row = _summary(run, model, 40, 10.0)
        assert math.isnan(row["ia_mean_hz"]) and math.isnan(row["ia_max_hz"])


def test_quick_release_quantities(run):
    """Model 9: the quick-release analysis's own numbers; the CE shortens after a release below
    Fmax and lengthens above it."""
    fmax = mp.saturation_point(run(9, 100, 0.0))
    below, above = run(9, 100, round(0.5 * fmax, 6)), run(9, 100, round(2.5 * fmax, 6))
    rb, ra = S.summarize(below), S.summarize(above)
    assert rb["release_ce_shortening_50ms_mm"] > 0.1 and ra["release_ce_shortening_50ms_mm"] < -0.1
    assert abs(rb["release_force_ratio"] - 0.5) < 1e-6 and abs(ra["release_force_ratio"] - 2.5) < 1e-6
    for df, row in ((below, rb), (above, ra)):
        assert abs(row["release_velocity_cm_s"] / qr.derivative_velocity(df) - 1.0) < 1e-9
        k = qr.release_index(df)
        assert row["release_ce_length_mm"] == df.ce_length_mm.iloc[k - 1]
        k50 = k + int(round(0.05 / 1e-4))
        assert row["release_ce_shortening_50ms_mm"] == df.ce_length_mm.iloc[k - 1] - df.ce_length_mm.iloc[k50]
    for args in [(4, 100, 2.0), (1, 100), (9, 100, 2.0, 0.5)]:  # no release, or none within the run
        row = _summary(run, *args)
        assert all(math.isnan(row[c.name]) for c in S.RESULT_COLUMNS if c.name.startswith("release_"))


def test_analysis_columns_only(run):
    """A frame with only the columns `analyze` keeps: what they allow, NaN (None) for the rest."""
    for args in [(1, 100), (9, 100, 2.0)]:
        full = run(*args)
        lean = S.summarize(full[ANALYSIS_COLUMNS])
        whole = S.summarize(full)
        for c in ("saturation_point_N", "ending_point_mm", "peak_se_force_N", "buildup_time_s",
                  "final_ce_length_mm", "release_ce_length_mm", "release_force_ratio"):
            assert _same(lean[c], whole[c]), c
        for c in ("final_total_length_mm", "peak_ce_shortening_velocity_cm_s", "energy_residual",
                  "release_velocity_cm_s"):
            assert math.isnan(lean[c]), c
        assert lean["stimulus_count"] is None


def test_one_sample_run_has_a_row_with_a_reason(run):
    df = run(4, 100, 5.0, 0.2).iloc[::100000]
    row = S.summarize(df)
    assert math.isnan(row["saturation_point_N"]) and math.isnan(row["ending_point_mm"])
    assert math.isnan(row["buildup_time_s"]) and "steady window" in row["points_reason"]
    assert row["final_ce_length_mm"] == 40.0 and row["stimulus_count"] == 1  # what t = 0 does say
    assert S.to_table([row]).num_rows == 1


def test_missing_time_is_an_input_error(run):
    with pytest.raises(mp.InputError, match="'time_s'"):
        S.summarize(run(1, 100)[["se_force_N"]])
    with pytest.raises(mp.InputError, match="'time_s'"):
        S.summarize_columns({"se_force_N": np.zeros(3)}, {})


def test_frame_and_array_paths_give_the_same_row(run):
    """summarize(frame) reads the frame's columns; summarize_columns takes the arrays (what the
    pipeline hands it): the same row either way."""
    for a in [(1, 100), (7, 40, 10.0), (9, 100, 2.0)]:
        frame = run(*a)
        fast = S.summarize(frame)
        arrays = {c: frame[c].to_numpy() for c in frame.columns}
        slow = S.summarize_columns(arrays, frame.attrs["musclepipe"])
        assert list(slow) == list(fast) and all(_same(slow[k], fast[k]) for k in fast)


def test_table_is_typed_filled_and_small(run, tmp_path):
    """Typed columns with units; a parameter column for every parameter some row changes (thesis
    value where a row does not); <= 500 bytes a row in Parquet even when every number differs."""
    rows = [_summary(run, 4, 100, 5.0), _summary(run, 4, 100, 5.0, None, (("se_stiffness", 3000.0),))]
    table = S.to_table(rows)
    assert table.schema.field("model").type == pa.int8() and table.schema.field("protocol").type == pa.string()
    assert table.column("se_stiffness").to_pylist() == [1500.0, 3000.0]
    assert table.schema.field("se_stiffness").metadata[b"unit"] == b"N/m"
    assert table.schema.field("saturation_point_N").metadata[b"unit"] == b"N"
    assert S.to_table(rows[:1], parameters=["pe_damping"]).column("pe_damping").to_pylist() == [49.0]
    with pytest.raises(mp.InputError, match="se_stiffness"):
        S.to_table(rows, parameters=[])  # would drop a changed parameter
    rng = np.random.default_rng(1)
    n = 10_000
    worst = []
    for i in range(n):  # random floats: nothing for the encoder to share between rows
        r = dict(rows[i % 2])
        r.update({c.name: float(rng.normal()) for c in S.RESULT_COLUMNS if c.type == "float64"})
        r.update(run_id=f"{rng.integers(2**63):016x}", load_N=float(rng.uniform(0, 20)),
                 stimulus_count=int(rng.integers(1000)))
        worst.append(r)
    path = tmp_path / "summary.parquet"
    pq.write_table(S.to_table(worst), path)
    assert path.stat().st_size / n <= 500
    assert pq.read_table(path).num_rows == n
    with pytest.raises(mp.InputError, match="not a parameter"):
        S.schema(["no_such_parameter"])
