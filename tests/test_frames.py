"""The frames over the kernel's output (musclepipe.frames): time_s shared by every frame of the
same clock, and still each frame's own under pandas's copy-on-write."""

import numpy as np
import pytest

import musclepipe as mp
from musclepipe import frames


def test_time_is_the_sample_clock_and_writes_stay_in_their_frame():
    a = mp.simulate(4, 100, 5.0, 0.05)
    b = mp.simulate(2, 60, 1.0, 0.05)
    np.testing.assert_array_equal(a.time_s.to_numpy(), np.arange(501) * 1e-4)
    if frames.SHARED_TIMES:
        assert np.shares_memory(a.time_s.to_numpy(), b.time_s.to_numpy())
    a.loc[0, "time_s"] = 99.0  # in place, as far as the user can tell
    a.iloc[1, 0] = 7.0
    b["time_s"] += 1.0
    c = mp.simulate(4, 100, 5.0, 0.05)
    assert a.time_s.iloc[:3].tolist() == [99.0, 7.0, 2e-4]
    assert b.time_s.iloc[0] == 1.0
    np.testing.assert_array_equal(c.time_s.to_numpy(), np.arange(501) * 1e-4)
    np.testing.assert_array_equal(frames.sample_times(501, 1e-4), np.arange(501) * 1e-4)


def test_another_clock_gets_its_own_times():
    f = mp.simulate(1, 100, 0.0, 0.01, {"filter_period": 2e-4})
    np.testing.assert_array_equal(f.time_s.to_numpy(), np.arange(51) * 2e-4)


@pytest.mark.parametrize("columns", [None, ["se_force_N"], ["stimulus_count"], []])
def test_frames_without_the_pandas_internals_are_the_same(monkeypatch, columns):
    shared = mp.simulate(7, 60, 2.0, 0.05, columns=columns)
    monkeypatch.setattr(frames, "SHARED_TIMES", False)
    frames._times.cache_clear()
    try:
        plain = mp.simulate(7, 60, 2.0, 0.05, columns=columns)
    finally:
        frames._times.cache_clear()
    assert list(plain.columns) == list(shared.columns) and list(plain.dtypes) == list(shared.dtypes)
    for col in shared.columns:
        np.testing.assert_array_equal(plain[col].to_numpy(), shared[col].to_numpy())
    assert not np.shares_memory(plain.time_s.to_numpy(), shared.time_s.to_numpy())
    assert shared.stimulus_count.dtype == np.int64 if "stimulus_count" in shared else True
