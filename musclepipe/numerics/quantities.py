"""The thesis's derived quantities (§5.1).

Saturation point: (upper + lower)/2 of the steady ripple of the SE force; ending point: the same
for the CE length.  The steady ripple is read over a window of whole stimulation periods ending
at ``end_s`` (default: the end of the run; for Model 9 the end of the hold phase).

Both return a plain float.  Where the frame cannot show a steady ripple -- a run shorter than
the window, one that ends before the hold does, or one sampled so coarsely that the window holds
fewer than :data:`MIN_WINDOW_SAMPLES` samples (``output.every`` in a sweep) -- they return NaN,
and :func:`window_reason` says why in one line (``None`` when the points are measured).  A frame
without the column a quantity needs raises an :class:`~musclepipe.errors.InputError` naming the
column and the columns the frame has.

The array forms (:func:`steady_window`, :func:`mid_ripple_of`, :func:`hold_end`) are what
:mod:`musclepipe.numerics.summary` uses on a run's column arrays; the DataFrame forms give the
same numbers; :func:`trailing_extremes` is the running extreme over a trailing window that the
summary's build-up search reads.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Mapping

import numpy as np

from musclepipe.errors import InputError
from musclepipe.model.parameters import BY_NAME

if TYPE_CHECKING:  # only a frame's readers need it, and they have a frame
    import pandas as pd

#: Window length over which the ripple's extremes are read: two 20 Hz periods.
WINDOW_S = 0.1
#: Fewest samples in the window for its extremes to be those of the ripple: four per period of
#: the fastest thesis train (100 Hz, 10 ms).  A run kept every 25 samples (2.5 ms) still has
#: them; one kept every 100 (10 ms) samples each 100 Hz period at one phase only, so its "max"
#: and "min" would be one point of the ripple.
MIN_WINDOW_SAMPLES = 40
_TOL = 1e-12  # s: sample times are k * filter_period, off by rounding only


def require_columns(df: object, columns: tuple[str, ...], purpose: str) -> None:
    """One-line :class:`InputError` unless ``df`` is a DataFrame with all of ``columns``."""
    import pandas as pd

    if not isinstance(df, pd.DataFrame):
        raise InputError(f"{purpose} needs a DataFrame from musclepipe.simulate, not {type(df).__name__}")
    missing = [c for c in columns if c not in df.columns]
    if missing:
        have = ", ".join(map(str, df.columns)) or "none"
        raise InputError(f"{purpose} needs column {missing[0]!r}, which this run does not have "
                         f"(its columns: {have})")


def hold_end(meta: Mapping) -> float | None:
    """End of the hold phase (s) of a quick-release run (the last sample before the release),
    None for every other end condition.  ``meta``: ``df.attrs["musclepipe"]``."""
    if meta.get("end") == "held_then_free":
        p = meta.get("parameters") or {}
        release = p.get("release_time", BY_NAME["release_time"].value)
        return release - p.get("filter_period", BY_NAME["filter_period"].value)
    return None


def steady_window(t: np.ndarray, end_s: float | None = None, window_s: float = WINDOW_S) -> slice | str:
    """The samples of the steady window (t in (end - window, end], as an index slice of the
    increasing times ``t``), or one line saying why the run has no steady window."""
    if len(t) == 0:
        return "the run has no samples"
    first, last = float(t[0]), float(t[-1])
    end = last if end_s is None else float(end_s)
    if end > last + _TOL:
        return f"the run ends at {last:g} s, before the steady window ends (at {end:g} s, the end of the hold)"
    if first > end - window_s + _TOL:
        return (f"the run's samples span {end - first:g} s ({first:g} .. {end:g} s), "
                f"shorter than the {window_s:g} s steady window")
    lo = int(np.searchsorted(t, end - window_s - _TOL, side="right"))
    hi = int(np.searchsorted(t, end + _TOL, side="right"))
    if hi - lo < MIN_WINDOW_SAMPLES:
        step = (last - first) / max(1, len(t) - 1)
        return (f"only {hi - lo} samples in the {window_s:g} s steady window (one every {step:g} s); "
                f"the ripple needs at least {MIN_WINDOW_SAMPLES}")
    return slice(lo, hi)


def mid_ripple_of(x: np.ndarray, axis: int | None = None):
    """(max + min) / 2 of the samples ``x`` of a steady window (a float); with ``axis``, of each
    run's along it (an array: the same numbers, run by run)."""
    mid = 0.5 * (np.max(x, axis=axis) + np.min(x, axis=axis))
    return float(mid) if axis is None else mid


def _meta(df: pd.DataFrame) -> Mapping:
    return df.attrs.get("musclepipe", {})


def window_reason(df: pd.DataFrame, end_s: float | None = None, window_s: float = WINDOW_S) -> str | None:
    """Why :func:`saturation_point` and :func:`ending_point` of ``df`` are NaN (one line), or
    None when its steady window is covered and they are measured."""
    require_columns(df, ("time_s",), "the steady window")
    end = hold_end(_meta(df)) if end_s is None else end_s
    w = steady_window(df["time_s"].to_numpy(), end, window_s)
    return w if isinstance(w, str) else None


def mid_ripple(df: pd.DataFrame, column: str, end_s: float | None = None, window_s: float = WINDOW_S) -> float:
    """Mid-ripple of ``column`` over the steady window ending at ``end_s`` (default: the end of
    the run); NaN when the window is not covered (:func:`window_reason`)."""
    require_columns(df, ("time_s", column), f"the mid-ripple of {column}")
    w = steady_window(df["time_s"].to_numpy(), end_s, window_s)
    if isinstance(w, str):
        return math.nan
    return mid_ripple_of(df[column].to_numpy()[w])


def saturation_point(df: pd.DataFrame) -> float:
    """Saturation point (N): mid-ripple SE force in the steady state (Tables 5.1, 5.3, 5.5).
    NaN when the run shows no steady window (:func:`window_reason` says why)."""
    require_columns(df, ("time_s", "se_force_N"), "the saturation point")
    return mid_ripple(df, "se_force_N", hold_end(_meta(df)))


def ending_point(df: pd.DataFrame) -> float:
    """Ending point (mm): mid-ripple CE length in the steady state (Tables 5.2, 5.4).
    NaN when the run shows no steady window (:func:`window_reason` says why)."""
    require_columns(df, ("time_s", "ce_length_mm"), "the ending point")
    return mid_ripple(df, "ce_length_mm", hold_end(_meta(df)))


def trailing_extremes(x: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(max, min) of every full trailing window of ``n`` samples along the last axis: element j
    is the extreme of x[..., j .. j + n - 1] (the window ending at sample j + n - 1),
    x.shape[-1] - n + 1 of each.

    The van Herk/Gil-Werman method, in numpy: over blocks of n samples, the running extreme from
    each block's start (g) and to its end (h); a window of n samples starting inside a block
    ends inside the next, so its extreme is that of h at its start and g at its end.  O(len(x))
    whatever n, and exact (an extreme is one of the samples): the same numbers as
    ``scipy.ndimage.maximum_filter1d`` and ``minimum_filter1d`` on the full windows, without
    importing scipy.ndimage in every sweep worker."""
    x = np.asarray(x, dtype=np.float64)
    m = x.shape[-1]
    if not 1 <= n <= m:
        raise ValueError(f"window of {n} samples over {m}")
    lead = x.shape[:-1]
    pad = np.broadcast_to(x[..., -1:], (*lead, (-m) % n))
    blocks = np.concatenate([x, pad], axis=-1).reshape(*lead, -1, n)
    out = []
    for op in (np.maximum, np.minimum):
        g = op.accumulate(blocks, axis=-1).reshape(*lead, -1)
        h = op.accumulate(blocks[..., ::-1], axis=-1)[..., ::-1].reshape(*lead, -1)
        out.append(op(h[..., :m - n + 1], g[..., n - 1:m]))
    return out[0], out[1]
