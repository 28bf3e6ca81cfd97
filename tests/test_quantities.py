"""Saturation and ending points (§5.1, musclepipe.numerics.quantities): the thesis tables' numbers
unchanged, NaN with a one-line reason where a run shows no steady ripple, and a one-line
InputError for a missing column."""

import math

import numpy as np
import pytest

import musclepipe as mp
from musclepipe.numerics import quantities as q


def _mask_mid_ripple(df, column, end_s):
    """§5.1 by a boolean time mask, the index window's independent form: (max + min)/2 over
    t in (end - 0.1, end]."""
    t = df["time_s"].to_numpy()
    end = t[-1] if end_s is None else end_s
    sel = (t > end - 0.1 - 1e-12) & (t <= end + 1e-12)
    x = df[column].to_numpy()[sel]
    return 0.5 * (float(np.max(x)) + float(np.min(x)))


def _hold_end(df):
    p = df.attrs["musclepipe"]["parameters"]
    return p["release_time"] - p["filter_period"] if df.attrs["musclepipe"]["end"] == "held_then_free" else None


@pytest.mark.parametrize("model,frequency,load,every", [
    (1, 100, 0.0, 1), (1, 60, 0.0, 1), (5, 80, 0.0, 1), (9, 100, 0.0, 1), (9, 20, 0.0, 1), (4, 40, 5.0, 1),
    (7, 40, 10.0, 1), (1, 100, 0.0, 10), (9, 60, 0.0, 10), (4, 100, 5.0, 25),
])
def test_points_are_the_mask_formula_bit_for_bit(run, model, frequency, load, every):
    """The table cells depend on these numbers: the index-slice window gives exactly the floats
    of the boolean-mask window, on full and thinned frames (a sweep's ``output.every``)."""
    df = run(model, frequency, load).iloc[::every]
    end = _hold_end(df)
    assert mp.saturation_point(df) == _mask_mid_ripple(df, "se_force_N", end)
    assert mp.ending_point(df) == _mask_mid_ripple(df, "ce_length_mm", end)
    assert q.window_reason(df) is None


def test_one_sample_run_is_nan_with_a_reason(run):
    """``output.every=100000``, ``duration=0.2`` keeps the sample at t = 0 only: NaN, not a
    saturation point of ~0 N and an ending point of 40 mm read off one sample."""
    df = run(4, 100, 5.0, 0.2).iloc[::100000]
    assert len(df) == 1
    assert math.isnan(mp.saturation_point(df)) and math.isnan(mp.ending_point(df))
    reason = q.window_reason(df)
    assert "shorter than the 0.1 s steady window" in reason and "\n" not in reason


def test_a_run_shorter_than_the_window_is_nan(run):
    df = run(1, 100, 0.0, 0.05)
    assert math.isnan(mp.saturation_point(df))
    assert "0.05 s" in q.window_reason(df)


def test_a_quick_release_run_that_ends_in_the_hold_is_nan(run):
    """Model 9 reads the points at the end of the hold (1 s); a 0.5 s run never gets there (it
    raised a bare ValueError from an empty window)."""
    df = run(9, 100, 2.0, 0.5)
    assert math.isnan(mp.saturation_point(df)) and math.isnan(mp.ending_point(df))
    assert "before the steady window ends" in q.window_reason(df)


def test_coarse_sampling_is_nan_and_fine_enough_is_close(run):
    """Kept every 100 samples (10 ms), a 100 Hz run is sampled once a period at one phase (11
    samples in the window): NaN.  Every 25 samples (41) is within 1 % of the full frame."""
    df = run(1, 100)
    coarse = df.iloc[::100]
    assert math.isnan(mp.saturation_point(coarse))
    assert "only 11 samples" in q.window_reason(coarse)
    thin = df.iloc[::25]
    assert abs(mp.saturation_point(thin) / mp.saturation_point(df) - 1.0) < 0.01
    assert abs(mp.ending_point(thin) / mp.ending_point(df) - 1.0) < 0.01


def test_missing_column_is_a_one_line_input_error(run):
    """``ending_point`` on a frame without ``ce_length_mm``: an InputError naming it, not a KeyError."""
    df = run(1, 100)[["time_s", "se_force_N"]]
    with pytest.raises(mp.InputError) as err:
        mp.ending_point(df)
    msg = str(err.value)
    assert "'ce_length_mm'" in msg and "time_s, se_force_N" in msg and "\n" not in msg
    assert mp.saturation_point(df) == mp.saturation_point(run(1, 100))  # what it has still works
    with pytest.raises(mp.InputError, match="'se_force_N'"):
        mp.saturation_point(run(1, 100)[["time_s", "ce_length_mm"]])
    with pytest.raises(mp.InputError, match="'time_s'"):
        mp.saturation_point(run(1, 100)[["se_force_N"]])
    with pytest.raises(mp.InputError, match="needs a DataFrame"):
        mp.saturation_point(None)
