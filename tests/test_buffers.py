"""The output buffer pool (musclepipe.numerics.buffers): a buffer is reused only once nothing
refers to its memory (its lease was collected), so a result never changes because of a later
call; and once everything is dropped it is reused, not grown."""

import gc

import numpy as np
import pyarrow as pa

import musclepipe as mp
from musclepipe.numerics import buffers

COLS = ["se_force_N", "ce_length_mm"]


def _batch(loads, frequency=100):
    return mp.simulate_batch(4, [mp.RunSpec(frequency, load) for load in loads], 0.2, columns=COLS)


def _values(results):
    return [r.frame.to_numpy().copy() for r in results]


def _overwrite_with_other_runs():
    """Batches of the same shapes, other numbers: they land on any buffer the pool thinks free."""
    for _ in range(3):
        b = _batch([5.0, 6.0, 7.0], frequency=40)
        del b


def test_kept_results_are_never_overwritten():
    a = _batch([0.0, 1.0, 2.0])
    expected = _values(a)
    _overwrite_with_other_runs()
    for x, y in zip(_values(a), expected):
        np.testing.assert_array_equal(x, y)


def test_a_column_or_an_arrow_array_alone_keeps_its_buffer():
    a = _batch([0.0, 1.0, 2.0])
    col = a[1].frame["se_force_N"].to_numpy()
    arrow = pa.array(a[2].frame["ce_length_mm"].to_numpy())  # zero-copy: holds the memory
    kept_col, kept_arrow = col.copy(), arrow.to_numpy().copy()
    del a
    gc.collect()
    _overwrite_with_other_runs()
    np.testing.assert_array_equal(col, kept_col)
    np.testing.assert_array_equal(arrow.to_numpy(), kept_arrow)


def test_a_later_call_never_shares_memory_with_a_live_result():
    a = _batch([0.0, 1.0])
    b = _batch([0.0, 1.0])
    for x in a:
        for y in b:
            assert not np.shares_memory(x.frame.se_force_N.to_numpy(), y.frame.se_force_N.to_numpy())
    for x, y in zip(_values(a), _values(b)):
        np.testing.assert_array_equal(x, y)


def test_dropped_results_give_their_buffer_back():
    """(Other tests' live results may hold buffers too: only the changes are compared.)"""
    _batch([0.0, 1.0, 2.0, 3.0])  # dropped at once
    gc.collect()
    tracked, free = buffers.held_bytes()
    assert free > 0
    for _ in range(5):
        r = _batch([0.0, 1.0, 2.0, 3.0])
        busy_tracked, busy_free = buffers.held_bytes()
        assert busy_tracked == tracked and busy_free < free  # r's buffer: reused, in use
        del r
    assert buffers.held_bytes() == (tracked, free)  # not grown; free again


def test_the_pool_keeps_at_most_max_bytes(monkeypatch):
    gc.collect()
    tracked, free = buffers.held_bytes()
    # leased to results that earlier tests in this process still hold (a session cache; under
    # pytest-xdist any test may have run before this one): the cap is 1 MB beyond them
    cap = tracked - free + (1 << 20)
    monkeypatch.setattr(buffers, "MAX_BYTES", cap)
    results = [_batch([float(i), 1.0]) for i in range(4)]  # each ~0.1 MB x 2 columns x 2 runs
    assert buffers.held_bytes()[0] <= cap
    monkeypatch.setattr(buffers, "MAX_BYTES", 0)
    untracked = _batch([0.0])
    assert buffers.held_bytes()[0] <= cap
    del results
    gc.collect()
    _batch([0.0])  # the next take drops the free ones beyond MAX_BYTES
    assert buffers.held_bytes()[1] == 0
    np.testing.assert_array_equal(untracked[0].frame.to_numpy(), _batch([0.0])[0].frame.to_numpy())
