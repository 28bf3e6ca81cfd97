"""The kernel's output memory (musclepipe.numerics.buffers): new for every call by default, so a
result never changes because of a later call; reused across calls only through a Workspace the
caller passes, and then exactly as documented."""

import numpy as np
import pytest

import musclepipe as mp
from musclepipe.numerics.buffers import Workspace

COLS = ["se_force_N", "ce_length_mm"]


def _batch(loads, frequency=100, **kw):
    return mp.simulate_batch(4, [mp.RunSpec(frequency, load) for load in loads], 0.05, columns=COLS, **kw)


def _values(results):
    return [r.frame.to_numpy().copy() for r in results]


def _shares(a, b):
    return any(np.shares_memory(x.frame[c].to_numpy(), y.frame[c].to_numpy()) for x in a for y in b for c in COLS)


def test_without_a_workspace_results_never_change_nor_alias_later_ones():
    a = _batch([0.0, 1.0, 2.0])
    expected = _values(a)
    col = a[1].frame["se_force_N"].to_numpy()  # a column alone, its frame dropped
    kept_col = col.copy()
    del a[1]
    for _ in range(3):  # the same shapes, other numbers: would land on a's memory if it were reused
        b = _batch([5.0, 6.0, 7.0], frequency=40)
        assert not _shares(a, b)
        del b
    np.testing.assert_array_equal(col, kept_col)
    for x, y in zip(_values(a), expected[::2]):
        np.testing.assert_array_equal(x, y)


def test_a_workspace_is_reused_by_the_next_call_and_gives_the_same_numbers():
    ws = Workspace()
    plain = _values(_batch([5.0, 6.0], frequency=40))
    first = _batch([0.0, 1.0], workspace=ws)
    held = ws.nbytes
    assert held > 0
    second = _batch([5.0, 6.0], frequency=40, workspace=ws)
    assert ws.nbytes == held  # the same memory, not more
    assert _shares(first, second)  # as documented: the later call wrote over the earlier frames
    for x, y, z in zip(_values(second), plain, _values(first)):
        np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(z, y)


def test_one_call_takes_distinct_memory_for_each_kernel_call():
    """Runs of two sample clocks go to two kernel calls: their frames must not overlap."""
    ws = Workspace()
    specs = [mp.RunSpec(100, 1.0), mp.RunSpec(100, 1.0, {"filter_period": 2e-4}), mp.RunSpec(100, 2.0)]
    res = mp.simulate_batch(4, specs, 0.05, columns=COLS, workspace=ws)
    alone = [mp.simulate(4, s.frequency, s.load, 0.05, s.overrides, columns=COLS) for s in specs]
    assert not _shares(res[:1], res[1:2]) and not _shares(res[1:2], res[2:])
    for r, df in zip(res, alone):
        np.testing.assert_array_equal(r.frame.to_numpy(), df.to_numpy())


def test_a_workspace_grows_for_a_larger_call():
    ws = Workspace()
    _batch([1.0], workspace=ws)
    small = ws.nbytes
    big = _batch([1.0, 2.0, 3.0], workspace=ws)
    assert ws.nbytes == 3 * small
    again = _batch([4.0], workspace=ws)  # fits in the grown memory
    assert ws.nbytes == 3 * small and _shares(big, again)


def test_take_rewinds_to_the_same_memory_in_order():
    ws = Workspace()
    a, b = ws.take((2, 3)), ws.take((4,))
    assert a.shape == (2, 3) and b.shape == (4,) and not np.shares_memory(a, b)
    ws.rewind()
    a2, b2 = ws.take((3, 2)), ws.take((2,))
    assert np.shares_memory(a, a2) and np.shares_memory(b, b2) and not np.shares_memory(a2, b2)


def test_a_bad_workspace_is_an_input_error():
    with pytest.raises(mp.InputError, match="workspace"):
        _batch([1.0], workspace={})
