"""The quick-release result table: every method's rms error in fv, per frequency (SPEC §8).

The thesis's methods are scored as the thesis compares them (F/Fmax against fv(44 v/Vmax)/fv(0)
over the loads); ours and its ablations over every used sample of the inversion.
"""

from __future__ import annotations

import functools
import math
from typing import Sequence

import numpy as np
import pandas as pd

from musclepipe.analysis.quickrelease.inversion import ABLATIONS, binned_relation, ours_samples, rms
from musclepipe.analysis.quickrelease.runs import Release, source, thesis_runs, wide_protocol
from musclepipe.analysis.quickrelease.thesis_methods import thesis_points
from musclepipe.model.relations import fv

#: The accuracy our inversion must reach: rms fv error <= 5 % of fv(0) (per sample and binned).
TARGET_RMS = 0.05
#: Our inversion on the two protocols (rows of the table besides the thesis methods and ablations).
OURS_METHODS = ("ours-thesis-protocol", "ours-wide-protocol")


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
            fv_rms_error_binned=math.nan, vmax_cm_s=float(ok.v_cm_s.max()) if len(ok) else math.nan,
            fmax_N=float(g.fmax_N.iloc[0]),
        ))
    return rows


def _ours_rows(name: str, protocol: str, runs: Sequence[Release], **flags) -> list[dict]:
    s = ours_samples(runs, **flags)
    rows = []
    for f in dict.fromkeys(r.frequency for r in runs):
        sf = s[s.frequency_hz == f]
        fv0 = float(fv(f, 0.0))
        rel = binned_relation(s, f)
        rows.append(dict(
            method=name, protocol=protocol, frequency_hz=int(f), n_points=int(len(sf)),
            v_min_cm_s=float(sf.vf_cm_s.min()), v_max_cm_s=float(sf.vf_cm_s.max()),
            fv_rms_error=rms((sf.fv_estimate - sf.fv_true) / fv0),
            fv_rms_error_absolute_v=rms((sf.fv_estimate - sf.fv_true) / fv0),
            fv_rms_error_binned=rms((rel.fv_estimate - rel.fv_true) / fv0),
            vmax_cm_s=math.nan, fmax_N=float(next(r.fmax for r in runs if r.frequency == f)),
        ))
    return rows


COLUMNS = ("method", "protocol", "frequency_hz", "n_points", "v_range_cm_s", "v_min_cm_s", "v_max_cm_s",
           "fv_rms_error", "fv_rms_error_binned", "fv_rms_error_absolute_v", "vmax_cm_s", "fmax_N")


@functools.lru_cache(maxsize=1)
def _table(src) -> pd.DataFrame:
    rows = _thesis_rows(thesis_points(thesis_runs(src)))
    rows += _ours_rows("ours-thesis-protocol", "thesis", thesis_runs(src))
    rows += _ours_rows("ours-wide-protocol", "wide", wide_protocol(src))
    for protocol, runs in (("thesis", thesis_runs(src)), ("wide", wide_protocol(src))):
        for name, flags in ABLATIONS.items():
            rows += _ours_rows(f"ablation-{name}-{protocol}-protocol", protocol, runs, **flags)
    df = pd.DataFrame(rows)
    df["v_range_cm_s"] = df["v_max_cm_s"] - df["v_min_cm_s"]
    return df[list(COLUMNS)]


def quick_release_table(src=None) -> pd.DataFrame:
    """One row per method and frequency, from the runs of ``src`` (a RunSource or a data directory).

    fv_rms_error: rms error in fv as a fraction of fv(0): for the thesis's methods over the loads,
    F/Fmax against fv(44 v/Vmax)/fv(0) (the thesis's comparison); for ours over every used
    sample, fv estimate against the implemented fv at the reconstructed filtered velocity.
    fv_rms_error_binned (ours): the same over velocity bins (uniform weight over the range).
    fv_rms_error_absolute_v (thesis methods): the velocity taken in cm/s, not rescaled to Vmax.
    v_min/max_cm_s, v_range_cm_s: the velocities the method measured (ours: the filtered CE
    velocity over the used samples -- the range the protocol explores).
    """
    return _table(source(src)).copy()
