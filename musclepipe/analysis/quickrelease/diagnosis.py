"""Why the thesis's quick-release methods fail (§5.9): force-length, PE and damper, the fv
filter's lag and the tendons, measured on the simulator's own signals."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from musclepipe.analysis.quickrelease.runs import THESIS_FREQUENCIES_HZ, fmax, release_index, source, thesis_runs
from musclepipe.analysis.quickrelease.thesis_methods import derivative_velocity, extremes, middle_points
from musclepipe.model.parameters import resolve
from musclepipe.model.relations import FL_FACTOR, fl, fv


def diagnosis(src=None) -> pd.DataFrame:
    """Per frequency (runs of ``src``: a RunSource or a data directory), from the thesis protocol's runs at the smallest load (true model signals):

    CE length at release, L/Lo, fl there relative to its peak; PE force at release and its share
    of the tendon force; the CE's shortening in the first 50 ms and fl at its end; at the first
    middle point (where the thesis's best method reads its slope): CE velocity, filtered
    velocity, fv actually applied and fv at the unfiltered velocity, and the damper's and PE's
    share of the CE force; the share of the first swing of total length that is tendon recoil;
    the derivative method's velocity; the post-release oscillation period; and the range of the
    filtered CE velocity (what fv sees) after the release over all the protocol's loads at that
    frequency -- the part of the fv table the thesis protocol explores at all.
    """
    rows = []
    runs = thesis_runs(source(src))
    for f in THESIS_FREQUENCIES_HZ:
        r = min((x for x in runs if x.frequency == f), key=lambda x: x.load)
        df = r.frame
        p = df.attrs["musclepipe"]["parameters"]
        k = release_index(df)
        t = df.time_s.to_numpy()
        x = df.total_length_mm.to_numpy()
        L = df.ce_length_mm.to_numpy()
        v = df.ce_velocity_cm_s.to_numpy()
        vf = df.ce_velocity_filtered_cm_s.to_numpy()
        fce = df.ce_force_N.to_numpy()
        Lr = L[k - 1]
        pe_r = p["pe_stiffness"] * (Lr - p["pe_rest_length"] * 1e3) * 1e-3
        fse_r = float(df.se_force_N.iloc[k - 1])
        e = extremes(t, x, k)
        tmid, _ = middle_points(t, x, k)
        km = int(round(tmid[0] / p["filter_period"]))
        pe_m = p["pe_stiffness"] * (L[km] - p["pe_rest_length"] * 1e3) * 1e-3
        damp_m = p["pe_damping"] * v[km] * 1e-2  # force the damper takes from the CE while shortening
        k50 = k + int(round(0.05 / p["filter_period"]))
        w50 = slice(k, k50)
        damper_50 = float(np.mean(p["pe_damping"] * v[w50] * 1e-2) / np.mean(fce[w50]))
        pe_50 = float(np.mean(p["pe_stiffness"] * (L[w50] - p["pe_rest_length"] * 1e3) * 1e-3) / np.mean(fce[w50]))
        swing = x[k] - x[e[1]]
        ce_short = L[k] - L[e[1]]
        period = float(np.mean(np.diff(t[[i for j, i in enumerate(e) if j % 2 == 0][:4]])))
        vf_all = np.concatenate([x.frame.ce_velocity_filtered_cm_s.to_numpy()[release_index(x.frame):]
                                 for x in runs if x.frequency == f])
        rows.append(dict(
            frequency_hz=f, load_N=r.load, fmax_N=r.fmax, ce_length_release_mm=Lr, ce_ratio_release=Lr / 40.0,
            fl_release_rel_peak=float(fl(f, Lr / 40.0) / max(FL_FACTOR[f])), pe_force_release_N=pe_r,
            pe_share_of_tendon_force=pe_r / fse_r, ce_force_needed_release_N=fse_r - pe_r,
            ce_shortening_50ms_mm=Lr - L[k50], fl_rel_peak_50ms=float(fl(f, L[k50] / 40.0) / max(FL_FACTOR[f])),
            t_first_middle_ms=(tmid[0] - t[k]) * 1e3, v_first_middle_cm_s=v[km], vf_first_middle_cm_s=vf[km],
            fv_applied_first_middle=float(df.fv_factor.iloc[km] / fv(f, 0.0)),
            fv_at_unfiltered_v=float(fv(f, v[km]) / fv(f, 0.0)),
            damper_share_of_ce_force_first_middle=damp_m / fce[km], pe_share_of_ce_force_first_middle=pe_m / fce[km],
            damper_share_of_ce_force_50ms=damper_50, pe_share_of_ce_force_50ms=pe_50,
            first_swing_mm=swing, tendon_share_of_first_swing=1.0 - ce_short / swing,
            derivative_velocity_cm_s=derivative_velocity(df), oscillation_period_ms=period * 1e3,
            filter_delay_ms=0.5 * (p["filter_taps"] - 1) * p["filter_period"] * 1e3,
            explored_vf_min_cm_s=float(vf_all.min()), explored_vf_max_cm_s=float(vf_all.max()),
        ))
    return pd.DataFrame(rows)


def damper_cap(src, frequency: int, hold_overrides: tuple = ()) -> float:
    """Steady shortening velocity (cm/s) at zero load with the CE at its hold length: the root of
    b v = Fiso * fv(v)/fv(0) (PE ignored) -- what the damper allows the thesis protocol at best."""
    fiso = fmax(source(src), frequency, hold_overrides)
    b = resolve()["pe_damping"]
    return 100.0 * brentq(lambda vv: b * vv - fiso * float(fv(frequency, vv * 100.0) / fv(frequency, 0.0)), 0.0, 1.0)
