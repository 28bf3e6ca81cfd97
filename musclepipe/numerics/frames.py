"""The DataFrames of :func:`musclepipe.simulate` and :func:`musclepipe.simulate_batch`, built
over the kernel's output rows without a copy, on pandas's public API only.

* The float columns are one ``pd.DataFrame(rows.T, copy=False)``: a view of the run's rows of
  the output buffer (:mod:`musclepipe.numerics.buffers`), not a copy.  Those rows belong to this
  frame alone, so an in-place write into it changes nothing else.
* Every frame of a given length and ``filter_period`` has the same ``time_s`` (k * dt, the
  kernel's sample clock), so the frames share one read-only array of it instead of the kernel
  writing a time row per run (writing memory is most of what a column costs,
  docs/performance.md).  It is inserted as a :class:`pandas.Series` that this module keeps for
  the life of the process: pandas (>= 3, copy-on-write) then knows that the frames' time
  columns are views of that Series, so every in-place write (``df.loc[0, "time_s"] = ...``)
  copies the column first and changes only that frame.  A clock is never forgotten: with its
  Series gone, pandas would see no other reference and write into the read-only array (a
  ``ValueError``).  Clocks beyond :data:`MAX_SHARED_BYTES` get a private copy per frame instead.
"""

from __future__ import annotations

import functools
import threading
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # imported where a frame is made: a summaries-only sweep never loads pandas
    import pandas as pd

#: Bytes of shared sample clocks kept (for the process's life); later clocks are per frame.
MAX_SHARED_BYTES = 64 << 20

_clocks: dict[tuple[int, float], np.ndarray] = {}  # read-only arrays
_series: dict[tuple[int, float], pd.Series] = {}  # the same clocks as Series, made when a frame asks
_lock = threading.Lock()


def _sample_times(n_samples: int, dt: float, first: int = 0) -> np.ndarray:
    return np.arange(first, first + n_samples, dtype=np.float64) * dt  # exact integers k, times dt


def _clock(n_samples: int, dt: float) -> np.ndarray | None:
    """The shared read-only clock k * dt (k < n_samples), or None once :data:`MAX_SHARED_BYTES`
    of clocks are kept.  Call with ``_lock`` held."""
    key = (n_samples, dt)
    hit = _clocks.get(key)
    if hit is not None:
        return hit
    if 8 * (n_samples + sum(len(c) for c in _clocks.values())) > MAX_SHARED_BYTES:
        return None
    t = _sample_times(n_samples, dt)
    t.flags.writeable = False  # on the owner: no view of it can be made writeable again
    _clocks[key] = t
    return t


def _times(n_samples: int, dt: float) -> pd.Series:
    """The sample clock k * dt (k < n_samples) as a Series to insert into a frame: the shared
    read-only one, or a private one once :data:`MAX_SHARED_BYTES` of clocks are kept."""
    import pandas as pd

    key = (n_samples, dt)
    with _lock:
        hit = _series.get(key)
        if hit is not None:
            return hit
        t = _clock(n_samples, dt)
        if t is None:
            return pd.Series(_sample_times(n_samples, dt), copy=False)
        _series[key] = shared = pd.Series(t, copy=False)
        return shared


def sample_clock(n_samples: int, dt: float) -> np.ndarray:
    """The frames' ``time_s`` (k * dt, k < n_samples) as a read-only array (the shared one while
    :data:`MAX_SHARED_BYTES` allows): for code that reads the kernel's output without a frame."""
    with _lock:
        t = _clock(n_samples, dt)
    if t is None:
        t = _sample_times(n_samples, dt)
        t.flags.writeable = False
    return t


@functools.lru_cache(maxsize=64)
def _column_index(columns: tuple[str, ...]) -> pd.Index:
    import pandas as pd

    return pd.Index(("time_s",) + columns)


def build(columns: tuple[str, ...], rows: np.ndarray, dt: float, first: int = 0) -> pd.DataFrame:
    """The frame time_s + columns over rows (len(columns), n): the float columns as one block
    over the rows without a copy; stimulus_count, if kept (always the last in frame order), as
    int64 (a copy).  ``first``: the rows are samples first .. first + n - 1 of a run (a slice,
    :mod:`musclepipe.numerics.sliced`; its own clock, the same numbers as the whole run's)."""
    import pandas as pd

    n = rows.shape[1]
    has_count = bool(columns) and columns[-1] == "stimulus_count"
    n_float = len(columns) - has_count
    df = pd.DataFrame(rows[:n_float].T, copy=False)
    # integer labels while building, the names at the end: inserting into an Index of strings
    # (pandas 3's Arrow-backed str) costs several times more than the whole frame otherwise
    df.insert(0, -1, _times(n, dt) if first == 0 else pd.Series(_sample_times(n, dt, first), copy=False))
    if has_count:
        df.insert(n_float + 1, n_float, rows[n_float].astype(np.int64))
    df.columns = _column_index(columns).view()  # the frame's own Index: renaming it leaves others
    return df
