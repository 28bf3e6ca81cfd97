"""The thesis's derived quantities (§5.1).

Saturation point: (upper + lower)/2 of the steady ripple of the SE force; ending point: the same
for the CE length.  The steady ripple is read over a window of whole stimulation periods ending
at ``end_s`` (default: the end of the run; for Model 9 the end of the hold phase).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

#: Window length over which the ripple's extremes are read: two 20 Hz periods.
WINDOW_S = 0.1


def mid_ripple(df: pd.DataFrame, column: str, end_s: float | None = None, window_s: float = WINDOW_S) -> float:
    t = df["time_s"].to_numpy()
    end = t[-1] if end_s is None else end_s
    sel = (t > end - window_s - 1e-12) & (t <= end + 1e-12)
    x = df[column].to_numpy()[sel]
    return 0.5 * (float(np.max(x)) + float(np.min(x)))


def _hold_end(df: pd.DataFrame) -> float | None:
    meta = df.attrs.get("musclepipe", {})
    if meta.get("end") == "held_then_free":
        # the last sample before the release
        return meta["parameters"]["release_time"] - meta["parameters"]["filter_period"]
    return None


def saturation_point(df: pd.DataFrame) -> float:
    """Saturation point (N): mid-ripple SE force in the steady state (Tables 5.1, 5.3, 5.5)."""
    return mid_ripple(df, "se_force_N", _hold_end(df))


def ending_point(df: pd.DataFrame) -> float:
    """Ending point (mm): mid-ripple CE length in the steady state (Tables 5.2, 5.4)."""
    return mid_ripple(df, "ce_length_mm", _hold_end(df))
