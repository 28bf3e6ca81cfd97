"""The quick-release result table: the thesis's methods' rms error in fv, per frequency (docs/spec.md §8).

The thesis's methods are given data only (the total length after the release, the load, Fmax
from the hold's force record) and are scored as the thesis compares them, F/Fmax against the
implemented fv at v/Vmax -- on each frequency's own table (:func:`~.thesis_methods.table_vmax`).
The exact model inversion is not a method (it is handed every true parameter) and is not in this
table: it is the simulator's round trip, :func:`~.inversion.roundtrip_table`.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pandas as pd

from musclepipe.analysis.quickrelease.inversion import rms
from musclepipe.analysis.quickrelease.runs import source, thesis_runs
from musclepipe.analysis.quickrelease.thesis_methods import thesis_points

#: What each kind of method is given (the notes and the report quote it).
GIVEN = {
    "thesis methods": "data only: the total length after the release, the load ef and Fmax, the saturation point "
                      "of the hold's force record; no parameter of the model",
    "round trip": "every true parameter of the run, the fl table, the twitch law, the stimulus times and the "
                  "500-tap filter, and noise-free samples on the solver's own grid: a test of our simulator, "
                  "not a measurement",
    "musclepipe identify": "measured length and force only, the muscle's parameters unknown within a prior "
                           "(docs/identify.md): the experimenter's method",
}

COLUMNS = ("method", "protocol", "frequency_hz", "n_points", "v_range_cm_s", "v_min_cm_s", "v_max_cm_s",
           "fv_rms_error", "fv_rms_error_absolute_v", "fv_rms_error_vmax44", "n_beyond_table_vmax44",
           "vmax_cm_s", "vmax_table_cm_s", "fmax_N")


def _thesis_rows(points: pd.DataFrame) -> list[dict]:
    rows = []
    for (m, f), g in points.groupby(["method", "frequency_hz"], sort=False):
        ok = g[np.isfinite(g.v_cm_s)]
        rows.append(dict(
            method=m, protocol="thesis", frequency_hz=int(f), n_points=int(len(ok)),
            v_min_cm_s=float(ok.v_cm_s.min()) if len(ok) else math.nan,
            v_max_cm_s=float(ok.v_cm_s.max()) if len(ok) else math.nan,
            fv_rms_error=rms(ok.f_norm - ok.fv_norm_at_v),
            fv_rms_error_absolute_v=rms(ok.f_norm - ok.fv_norm_at_v_absolute),
            fv_rms_error_vmax44=rms(ok.f_norm - ok.fv_norm_at_v44),
            n_beyond_table_vmax44=int(ok.beyond_table_44.sum()),
            vmax_cm_s=float(ok.v_cm_s.max()) if len(ok) else math.nan,
            vmax_table_cm_s=float(g.vmax_table_cm_s.iloc[0]), fmax_N=float(g.fmax_N.iloc[0]),
        ))
    return rows


@functools.lru_cache(maxsize=1)
def _table(src) -> pd.DataFrame:
    df = pd.DataFrame(_thesis_rows(thesis_points(thesis_runs(src))))
    df["v_range_cm_s"] = df["v_max_cm_s"] - df["v_min_cm_s"]
    return df[list(COLUMNS)]


def quick_release_table(src=None) -> pd.DataFrame:
    """One row per thesis method and frequency, from the runs of ``src`` (a RunSource or a data
    directory).

    fv_rms_error: rms over the loads of F/Fmax - fv(v/Vmax * V0(f))/fv(0), as a fraction of fv(0):
    the thesis's comparison on the frequency's own table (V0(f) = vmax_table_cm_s, where that
    table reaches zero).  fv_rms_error_absolute_v: the velocity taken in cm/s, not rescaled.
    fv_rms_error_vmax44: every frequency rescaled by 44 cm/s (the earlier scoring);
    n_beyond_table_vmax44: how many of its points fall past the table's zero, onto the negative
    extrapolation.  vmax_cm_s: the method's largest velocity (its Vmax); v_min/max_cm_s: the
    velocities it measured.
    """
    return _table(source(src)).copy()
