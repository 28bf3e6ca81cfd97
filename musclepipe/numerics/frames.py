"""The DataFrames of :func:`musclepipe.simulate` and :func:`musclepipe.simulate_batch`, built
over the kernel's output rows without a copy.

Every frame of a given length and ``filter_period`` has the same ``time_s`` (k * dt, the
kernel's sample clock), so the frames share one read-only array for it instead of the kernel
writing a time row per run (writing memory is most of what a column costs, see the README's
Speed section).  Sharing is safe because pandas (>= 3) copies on write: each frame's time block
is registered as a view of an anchor block this module keeps alive, so pandas sees another
reference and copies the block before any in-place write (``df.loc[0, "time_s"] = ...``).

That registration needs pandas's block internals (``new_block`` with ``refs``).  Where they
are missing (another pandas), frames get a private copy of the times through the public
``create_dataframe_from_blocks``: the same frames, a little slower.
"""

from __future__ import annotations

import functools
import threading

import numpy as np
import pandas as pd
from pandas.api.internals import create_dataframe_from_blocks

try:
    from pandas._libs.internals import BlockPlacement
    from pandas.core.internals.blocks import new_block
    from pandas.core.internals.managers import BlockManager

    SHARED_TIMES = True
except ImportError:  # pragma: no cover - depends on the pandas build
    SHARED_TIMES = False


#: Clocks kept beyond those a live frame uses (:func:`_times`).
SPARE_CLOCKS = 16
_clocks: dict[tuple[int, float], tuple[np.ndarray, object]] = {}
_lock = threading.Lock()


def _times(n_samples: int, dt: float):
    """(read-only times (1, n), the anchor block on them or None) of a sample clock.  A clock
    is forgotten only once no frame uses its times (its anchor has no other reference), so a
    live frame's time block always has a sibling and pandas copies it before writing."""
    key = (n_samples, dt)
    with _lock:
        hit = _clocks.get(key)
        if hit is not None:
            return hit
        if len(_clocks) >= SPARE_CLOCKS:
            for k in [k for k, (_, a) in _clocks.items() if a is None or not a.refs.has_reference()]:
                del _clocks[k]
        t = np.arange(n_samples, dtype=np.float64) * dt
        t.flags.writeable = False  # on the owner, so no view can be made writeable again
        t = t[None, :]
        anchor = new_block(t, BlockPlacement(slice(0, 1)), ndim=2) if SHARED_TIMES else None
        _clocks[key] = (t, anchor)
        return t, anchor


@functools.lru_cache(maxsize=64)
def _column_index(columns: tuple[str, ...]) -> pd.Index:
    return pd.Index(("time_s",) + columns)


def _columns(columns: tuple[str, ...]) -> pd.Index:
    """A frame's own column Index (a view: renaming it leaves the other frames' alone)."""
    return _column_index(columns).view()


def build(columns: tuple[str, ...], rows: np.ndarray, dt: float) -> pd.DataFrame:
    """The frame time_s + columns over rows (len(columns), n): the float columns as one block
    of rows without a copy; stimulus_count, if kept (always the last in frame order), as an
    integer block."""
    n = rows.shape[1]
    has_count = bool(columns) and columns[-1] == "stimulus_count"
    n_float = len(columns) - has_count
    times, anchor = _times(n, dt)
    parts = [(times if SHARED_TIMES else times.copy(), slice(0, 1), anchor)]
    if n_float:
        parts.append((rows[:n_float], slice(1, 1 + n_float), None))
    if has_count:
        parts.append((rows[n_float:].astype(np.int64), slice(1 + n_float, 2 + n_float), None))
    if not SHARED_TIMES:
        return create_dataframe_from_blocks([(v, np.arange(s.start, s.stop)) for v, s, _ in parts],
                                            index=pd.RangeIndex(n), columns=_columns(columns))
    blocks = tuple(new_block(v, BlockPlacement(s), ndim=2, refs=None if a is None else a.refs) for v, s, a in parts)
    mgr = BlockManager(blocks, [_columns(columns), pd.RangeIndex(n)], verify_integrity=False)
    return pd.DataFrame._from_mgr(mgr, axes=mgr.axes)
