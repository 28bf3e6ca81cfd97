"""The output buffer pool (musclepipe.numerics.buffers): a buffer is reused only once nothing refers to it."""

import gc

import numpy as np

import musclepipe as mp
from musclepipe.numerics import buffers

COLS = ["se_force_N", "ce_length_mm"]


def _batch(loads, frequency=100):
    return mp.simulate_batch(4, [mp.RunSpec(frequency, load) for load in loads], 0.2, columns=COLS)


def _values(results):
    return [r.frame.to_numpy().copy() for r in results]


def test_kept_results_are_never_overwritten():
    a = _batch([0.0, 1.0, 2.0])
    expected = _values(a)
    col = a[1].frame["se_force_N"].to_numpy()  # a column alone keeps its buffer busy too
    kept_col = col.copy()
    del a
    gc.collect()
    for _ in range(3):  # same shapes: would land on a's buffer if it were taken for free
        b = _batch([5.0, 6.0, 7.0], frequency=40)
        del b
    np.testing.assert_array_equal(col, kept_col)
    c = _batch([0.0, 1.0, 2.0])
    again = _batch([0.0, 1.0, 2.0])
    for x, y in zip(_values(c), _values(again)):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(_values(c), expected):
        np.testing.assert_array_equal(x, y)


def test_dropped_results_give_their_buffer_back():
    _batch([0.0, 1.0, 2.0, 3.0])  # dropped at once
    gc.collect()
    tracked, free = buffers.held_bytes()
    for _ in range(5):
        r = _batch([0.0, 1.0, 2.0, 3.0])
        busy_tracked, busy_free = buffers.held_bytes()
        assert busy_free < busy_tracked  # r's buffer is in use
        del r
    assert buffers.held_bytes()[0] == tracked  # reused, not grown
    assert buffers.held_bytes()[1] == buffers.held_bytes()[0]  # all free again


def test_the_pool_keeps_at_most_max_bytes(monkeypatch):
    monkeypatch.setattr(buffers, "MAX_BYTES", 1 << 20)
    results = [_batch([float(i), 1.0]) for i in range(4)]  # each ~0.1 MB x 3 rows x 2 runs
    assert buffers.held_bytes()[0] <= 1 << 20
    monkeypatch.setattr(buffers, "MAX_BYTES", 0)
    untracked = _batch([0.0])
    assert buffers.held_bytes()[0] <= 1 << 20
    assert untracked[0].frame.se_force_N.notna().all() and len(results) == 4
