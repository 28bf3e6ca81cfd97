"""The frames over the kernel's output (musclepipe.numerics.frames): time_s shared by every frame of the
same clock, and still each frame's own under pandas's copy-on-write."""

import numpy as np
import pytest

import musclepipe as mp
from musclepipe.numerics import frames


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


def test_another_clock_gets_its_own_times():
    f = mp.simulate(1, 100, 0.0, 0.01, {"filter_period": 2e-4})
    np.testing.assert_array_equal(f.time_s.to_numpy(), np.arange(51) * 2e-4)


@pytest.mark.parametrize("columns", [None, ["se_force_N"], ["stimulus_count"], []])
def test_frames_without_the_pandas_internals_are_the_same(monkeypatch, columns):
    shared = mp.simulate(7, 60, 2.0, 0.05, columns=columns)
    monkeypatch.setattr(frames, "SHARED_TIMES", False)
    monkeypatch.setattr(frames, "_clocks", {})  # the shared clocks come back afterwards
    plain = mp.simulate(7, 60, 2.0, 0.05, columns=columns)
    assert list(plain.columns) == list(shared.columns) and list(plain.dtypes) == list(shared.dtypes)
    for col in shared.columns:
        np.testing.assert_array_equal(plain[col].to_numpy(), shared[col].to_numpy())
    assert not np.shares_memory(plain.time_s.to_numpy(), shared.time_s.to_numpy())
    assert shared.stimulus_count.dtype == np.int64 if "stimulus_count" in shared else True


def test_a_frame_stays_writable_after_many_other_clocks():
    """A clock whose times a live frame uses is never forgotten (else pandas would see no other
    reference and write into the shared read-only array)."""
    first = mp.simulate(1, 100, 0.0, 0.005, columns=["se_force_N"])
    others = [mp.simulate(1, 100, 0.0, 0.005 + 1e-4 * (i + 1), columns=[]) for i in range(frames.SPARE_CLOCKS + 5)]
    assert len(frames._clocks) > frames.SPARE_CLOCKS  # first's clock and the others' are all in use
    first.loc[0, "time_s"] = -1.0
    first.iloc[1, 0] = -2.0
    again = mp.simulate(1, 100, 0.0, 0.005, columns=[])
    assert first.time_s.iloc[:2].tolist() == [-1.0, -2.0]
    np.testing.assert_array_equal(again.time_s.to_numpy(), np.arange(51) * 1e-4)
    del others


def test_the_shared_times_cannot_be_made_writable():
    t = mp.simulate(1, 100, 0.0, 0.005, columns=[]).time_s.to_numpy()
    with pytest.raises(ValueError):
        t.flags.writeable = True


def test_index_and_columns_are_each_frames_own():
    a = mp.simulate(1, 100, 0.0, 0.005, columns=["se_force_N"])
    b = mp.simulate(1, 100, 0.0, 0.005, columns=["se_force_N"])
    a.index.name = "sample"
    a.columns.name = "quantity"
    c = mp.simulate(1, 100, 0.0, 0.005, columns=["se_force_N"])
    assert b.index.name is None and b.columns.name is None
    assert c.index.name is None and c.columns.name is None
