"""The frames over the kernel's output (musclepipe.numerics.frames): time_s shared by every frame of
the same clock and read-only, yet each frame's own under pandas's copy-on-write; the columns
asked for, with their dtypes."""

import numpy as np
import pytest

import musclepipe as mp
from musclepipe.numerics import frames

CLOCK = np.arange(501) * 1e-4  # 0.05 s at the default filter_period


def _write_time(df):
    df.loc[0, "time_s"] = 99.0


#: In-place writes a user may make; each must change its own frame only, and never raise.
WRITES = {
    "loc": _write_time,
    "iloc": lambda df: df.iloc.__setitem__((1, 0), 7.0),
    "at": lambda df: df.at.__setitem__((2, "time_s"), 5.0),
    "iat": lambda df: df.iat.__setitem__((3, 0), 4.0),
    "slice": lambda df: df.loc.__setitem__((slice(0, 3), "time_s"), -1.0),
    "augmented": lambda df: df.__setitem__("time_s", df["time_s"] + 1.0),
    "every cell": lambda df: df.iloc.__setitem__((slice(None), slice(None)), 0.0),
    "clip inplace": lambda df: df.clip(lower=0.01, inplace=True),
    "fillna inplace": lambda df: df.fillna(-3.0, inplace=True),
}


def test_time_is_the_sample_clock_shared_by_every_frame_of_it():
    a = mp.simulate(4, 100, 5.0, 0.05)
    b = mp.simulate(2, 60, 1.0, 0.05, columns=["se_force_N"])
    np.testing.assert_array_equal(a.time_s.to_numpy(), CLOCK)
    np.testing.assert_array_equal(b.time_s.to_numpy(), CLOCK)
    assert np.shares_memory(a.time_s.to_numpy(), b.time_s.to_numpy())


@pytest.mark.parametrize("write", WRITES.values(), ids=WRITES.keys())
def test_a_write_changes_its_own_frame_only(write):
    a = mp.simulate(4, 100, 5.0, 0.05)
    b = mp.simulate(4, 100, 5.0, 0.05)
    before = b.to_numpy().copy()
    changed = a.copy()
    write(a)  # must not raise (the shared times are read-only)
    write(changed)  # the same write on a deep copy: what a must now hold
    np.testing.assert_array_equal(a.to_numpy(), changed.to_numpy())
    assert not np.array_equal(a.to_numpy(), before, equal_nan=True)  # the write did something
    np.testing.assert_array_equal(b.to_numpy(), before)
    np.testing.assert_array_equal(mp.simulate(4, 100, 5.0, 0.05).to_numpy(), before)


def test_a_write_into_a_column_taken_out_leaves_the_frames():
    a = mp.simulate(4, 100, 5.0, 0.05)
    t = a["time_s"]
    t.iloc[0] = 8.0
    assert t.iloc[0] == 8.0 and a.time_s.iloc[0] == 0.0
    np.testing.assert_array_equal(mp.simulate(4, 100, 5.0, 0.05).time_s.to_numpy(), CLOCK)


def test_a_write_into_one_run_of_a_batch_leaves_the_others():
    res = mp.simulate_batch(4, [mp.RunSpec(100, 1.0), mp.RunSpec(100, 2.0)], 0.05, columns=["se_force_N"])
    a, b = (r.frame for r in res)
    before = b.se_force_N.to_numpy().copy()
    a.loc[:, "se_force_N"] = 0.0
    a.iloc[0, 1] = 1.0
    assert a.se_force_N.iloc[:2].tolist() == [1.0, 0.0]
    np.testing.assert_array_equal(b.se_force_N.to_numpy(), before)


def test_another_clock_gets_its_own_times():
    f = mp.simulate(1, 100, 0.0, 0.01, {"filter_period": 2e-4})
    np.testing.assert_array_equal(f.time_s.to_numpy(), np.arange(51) * 2e-4)


def test_the_shared_times_are_read_only_and_cannot_be_made_writable():
    t = mp.simulate(1, 100, 0.0, 0.005, columns=[]).time_s.to_numpy()
    with pytest.raises(ValueError):
        t[0] = 1.0
    with pytest.raises(ValueError):
        t.flags.writeable = True


def test_clocks_past_the_shared_bytes_get_private_times(monkeypatch):
    shared = mp.simulate(1, 100, 0.0, 0.005, columns=[])
    kept = dict(frames._clocks)
    monkeypatch.setattr(frames, "MAX_SHARED_BYTES", 0)
    private = [mp.simulate(1, 100, 0.0, 0.005 + 1e-4 * i, columns=[]) for i in (1, 2, 2)]
    assert frames._clocks == kept  # none of the new clocks was kept
    assert not np.shares_memory(private[1].time_s.to_numpy(), private[2].time_s.to_numpy())
    np.testing.assert_array_equal(private[2].time_s.to_numpy(), np.arange(53) * 1e-4)
    for df in (private[1], shared):  # a clock kept before is still shared, both stay writable
        df.loc[0, "time_s"] = -1.0
    assert private[2].time_s.iloc[0] == 0.0
    assert mp.simulate(1, 100, 0.0, 0.005, columns=[]).time_s.iloc[0] == 0.0


@pytest.fixture(scope="module")
def full():
    return mp.simulate(7, 60, 2.0, 0.05)


@pytest.mark.parametrize("columns", [None, ["se_force_N"], ["stimulus_count"], ["stimulus_count", "ia_rate_hz"], []])
def test_the_columns_asked_for_with_their_dtypes_and_numbers(full, columns):
    df = mp.simulate(7, 60, 2.0, 0.05, columns=columns)
    every = list(full.columns[1:])  # the default: every sample column, in frame order
    wanted = every if columns is None else [c for c in every if c in columns]
    assert list(df.columns) == ["time_s", *wanted]
    assert df.index.equals(full.index)
    expected = {c: np.dtype(np.int64) if c == "stimulus_count" else np.dtype(np.float64) for c in df.columns}
    assert df.dtypes.to_dict() == expected
    for col in df.columns:
        np.testing.assert_array_equal(df[col].to_numpy(), full[col].to_numpy())


def test_index_and_columns_are_each_frames_own():
    a = mp.simulate(1, 100, 0.0, 0.005, columns=["se_force_N"])
    b = mp.simulate(1, 100, 0.0, 0.005, columns=["se_force_N"])
    a.index.name = "sample"
    a.columns.name = "quantity"
    c = mp.simulate(1, 100, 0.0, 0.005, columns=["se_force_N"])
    assert a.index.name == "sample" and a.columns.name == "quantity"
    assert b.index.name is None and b.columns.name is None
    assert c.index.name is None and c.columns.name is None
