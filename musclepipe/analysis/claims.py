"""The thesis's quantitative statements (docs/spec.md §9, chapter 5) as named, checkable claims.

Each claim reads the runs the statement is about from the sweep dataset (a
:class:`~musclepipe.analysis.runs.RunSource` over ``configs/thesis.toml``, which holds every one
of them) and returns the measured value, the expectation, the tolerance and a verdict.  Statements read off figures get 1 % or half a unit of
the last printed digit, whichever is larger.  A claim we do not reproduce but understand is
``known_deviation``, as a cell of ``musclepipe compare`` is: its tolerance is not loosened; instead
:data:`KNOWN_DEVIATIONS` measures the mechanism we name and pins it to a band, and the reason the
ledger prints is formatted from those measurements.  Outside the band, or for any other failing
claim, the verdict is ``fail`` (and ``musclepipe tables --claims`` exits 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from musclepipe.analysis.runs import THESIS_CONFIG, RunSource
from musclepipe.model.relations import FREQUENCIES_HZ
from musclepipe.numerics.quantities import ending_point, saturation_point

#: The configs whose runs the claims read.
CLAIMS_CONFIGS = (THESIS_CONFIG,)


@dataclass(frozen=True)
class Verdict:
    measured: str
    expected: str
    tolerance: str
    passed: bool


@dataclass(frozen=True)
class Deviation:
    """What a known deviation's check measured: ``within`` its pinned band or not, and the reason,
    formatted from the numbers it measured."""

    within: bool
    reason: str


@dataclass(frozen=True)
class Claim:
    name: str
    source: str
    check: Callable[[RunSource], Verdict]  # reads its runs from the source


def _near(measured: float, expected: float, decimals: int, unit: str) -> Verdict:
    tol = max(0.01 * abs(expected), 0.5 * 10.0 ** -decimals)
    return Verdict(f"{measured:.4g} {unit}", f"{expected:.{decimals}f} {unit}", f"±{tol:.3g} {unit}",
                   abs(measured - expected) <= tol)


def _ripple(x: np.ndarray, n: int = 2000) -> float:
    return float(np.max(x[-n:]) - np.min(x[-n:]))


def _buildup_times(src: RunSource) -> Verdict:
    """Time at which the mid-ripple SE force (over one period) first is within 2 % of saturation."""
    times = []
    for f in FREQUENCIES_HZ:
        df = src.frame(1, f)
        x = df.se_force_N.to_numpy()
        n = int(round(1.0 / f / 1e-4))
        w = np.lib.stride_tricks.sliding_window_view(x, n)
        mid = 0.5 * (w.max(axis=1) + w.min(axis=1))
        k = int(np.argmax(np.abs(mid / saturation_point(df) - 1.0) < 0.02)) + n - 1
        times.append(df.time_s.iloc[k])
    ok = all(0.1 <= t <= 0.3 for t in times)
    return Verdict(", ".join(f"{f} Hz: {t:.3f} s" for f, t in zip(FREQUENCIES_HZ, times)),
                   "about 0.2 s at every frequency", "0.1-0.3 s", ok)


def _twitch(src: RunSource, b: float) -> Verdict:
    df = src.frame(1, 100, twitch=True, overrides={"pe_damping": b})
    lmax, fmin = df.ce_length_mm.max(), df.se_force_N.min()
    if b == 49.0:
        return Verdict(f"max CE {lmax:.3f} mm, min SE {fmin:.3f} N", "CE > 40 mm and SE < 0 N briefly",
                       "strict inequality", lmax > 40.0 and fmin < 0.0)
    return Verdict(f"max CE {lmax:.6f} mm, min SE {fmin:.2e} N", "CE never > 40 mm, SE never < 0 N",
                   "1e-9", lmax <= 40.0 + 1e-9 and fmin >= -1e-9)


def _no_tetanus_without_damping(src: RunSource) -> Verdict:
    r0 = _ripple(src.frame(1, 100, overrides={"pe_damping": 0.0}).se_force_N.to_numpy())
    r = _ripple(src.frame(1, 100).se_force_N.to_numpy())
    return Verdict(f"ripple {r0:.2f} N (b=0) vs {r:.3f} N (b=49)", "no steady tetanus", "ripple > 10x", r0 > 10 * r)


def _heavy_muscle(src: RunSource) -> Verdict:
    r2 = _ripple(src.frame(1, 100, overrides={"muscle_mass": 0.2}).se_force_N.to_numpy())
    r = _ripple(src.frame(1, 100).se_force_N.to_numpy())
    return Verdict(f"ripple {r2:.3f} N (200 g) vs {r:.3f} N (20 g)", "smaller ripple", "strict", r2 < r)


def _pe30(src: RunSource, which: str) -> Verdict:
    df = src.frame(1, 100, overrides={"pe_rest_length": 0.030})
    if which == "sat":
        return _near(saturation_point(df), 15.0, 0, "N")
    return _near(ending_point(df), 19.4, 1, "mm")


def _m2_vmax(src: RunSource) -> Verdict:
    return _near(float(src.frame(2, 100, 0.0).ce_velocity_cm_s.max()), 44.2, 1, "cm/s")


def _m2_below_zero(src: RunSource) -> Verdict:
    mins = {f: float(src.frame(2, f, 0.0, duration=5.0).ce_length_mm.min()) for f in FREQUENCIES_HZ}
    ok = all(mins[f] < 0 for f in (60, 80, 100)) and all(mins[f] > 0 for f in (20, 40))
    return Verdict(", ".join(f"{f} Hz: {m:.1f} mm" for f, m in mins.items()),
                   "below 0 mm at 60, 80, 100 Hz only", "sign", ok)


def _m3_m4(src: RunSource) -> Verdict:
    a, b = src.frame(3, 100, 5.0), src.frame(4, 100, 5.0)
    ea, eb = ending_point(a), ending_point(b)

    def settle(df, e):
        x = df.ce_length_mm.to_numpy()
        return float(df.time_s.iloc[int(np.argmax(np.abs(x - e) < 0.5))])

    ta, tb = settle(a, ea), settle(b, eb)
    return Verdict(f"ends {ea:.3f} / {eb:.3f} mm, settle {ta:.3f} / {tb:.3f} s", "same ending point, Model 4 later",
                   "0.05 mm", abs(ea - eb) < 0.05 and tb > ta)


def _m4_stretch(src: RunSource) -> Verdict:
    df = src.frame(4, 100, 20.0)
    s = float(df.ce_length_mm.max() - 40.0)
    return Verdict(f"{s:.1f} mm", "about 100 mm", "80-120 mm", 80.0 <= s <= 120.0)


def _m7_holds(src: RunSource) -> Verdict:
    s = float(src.frame(7, 100, 20.0).ce_length_mm.max() - 40.0)
    return Verdict(f"{s:.2f} mm", "does not change much length", "< 10 mm", s < 10.0)


def _m5_spindle(src: RunSource) -> Verdict:
    s1, s5 = saturation_point(src.frame(1, 100)), saturation_point(src.frame(5, 100))
    s5b0 = saturation_point(src.frame(5, 100, overrides={"spindle_pe_damping": 0.0}))
    return Verdict(f"M1 {s1:.4f}, M5 {s5:.4f}, M5 b=0 {s5b0:.5f} N", "M5 slightly < M1; b=0 higher than M5",
                   "0 < M1 - M5 < 1 %", 0 < s1 - s5 < 0.01 * s1 and s5b0 > s5)


def _m5_tissue(src: RunSource) -> Verdict:
    df = src.frame(5, 100)
    strain = float(df.spindle_force_N.abs().max() / 20000.0 * 1e3)  # mm per tissue spring
    shortening = float(40.0 - df.ce_length_mm.min())
    return Verdict(f"{strain:.2e} mm vs CE {shortening:.1f} mm", "connective tissue does not change length",
                   "< 0.1 % of the CE length change", strain < 1e-3 * shortening)


def _m7_ia_5n(src: RunSource) -> Verdict:
    mx = {f: float(src.frame(7, f, 5.0).ia_rate_hz.max()) for f in FREQUENCIES_HZ}
    ok = all(mx[f] < 1e-9 for f in (60, 80, 100)) and all(mx[f] > 1.0 for f in (20, 40))
    return Verdict("largest over the run: " + ", ".join(f"{f} Hz: {m:.3g}" for f, m in mx.items()),
                   "0 at 100, 80, 60 Hz; > 0 at 40, 20 Hz",
                   "1e-9 Hz", ok)


def _m7_ia_25n(src: RunSource) -> Verdict:
    lv = [float(src.frame(7, f, 25.0).ia_rate_hz.iloc[-2000:].mean()) for f in FREQUENCIES_HZ]
    spread = (max(lv) - min(lv)) / np.mean(lv)
    return Verdict(f"{min(lv):.2f}-{max(lv):.2f} Hz", "same static Ia at every frequency", "spread < 2 %", spread < 0.02)


def _m7_slack(src: RunSource) -> Verdict:
    m = float(src.frame(7, 100, 0.0).spindle_se_length_mm.min())
    return Verdict(f"{m:.2f} mm", "spindle SE below 0 mm", "sign", m < 0.0)


def _m8_stop(src: RunSource) -> Verdict:
    df = src.frame(8, 100, 0.0)
    ia, m = float(df.ia_rate_hz.max()), float(df.spindle_se_length_mm.min())
    return Verdict(f"Ia max {ia:.2e} Hz, SE min {m:.6f} mm", "Ia 0, SE never below 0.25 mm", "1e-9",
                   ia < 1e-9 and m >= 0.25 - 1e-9)


def _m8_stretch(src: RunSource) -> Verdict:
    x = src.frame(8, 40, 10.0).ce_length_mm.to_numpy()[::1000]
    return Verdict(f"CE {x[0]:.1f} -> {x[-1]:.1f} mm", "continuous stretch", "CE length rises every 0.1 s",
                   bool(np.all(np.diff(x) > 0)))


def _m9_period(src: RunSource) -> Verdict:
    from scipy.signal import find_peaks

    df = src.frame(9, 100, 1.0)
    post = df[df.time_s > 1.0]
    pk, _ = find_peaks(post.total_length_mm.to_numpy())
    period = float(np.mean(np.diff(post.time_s.to_numpy()[pk][:5])))
    return _near(period, 0.044, 3, "s")


CLAIMS: tuple[Claim, ...] = (
    Claim("m1_buildup_time", "§5.1, Fig 5.1", _buildup_times),
    Claim("m1_pe30_saturation", "§5.1, Fig 5.5", lambda src: _pe30(src, "sat")),
    Claim("m1_pe30_ending", "§5.1, Fig 5.6", lambda src: _pe30(src, "end")),
    Claim("m1_twitch_overshoot", "§5.1, Figs 5.7-5.8", lambda src: _twitch(src, 49.0)),
    Claim("m1_twitch_b500_no_overshoot", "§5.1, Figs 5.9-5.10", lambda src: _twitch(src, 500.0)),
    Claim("m1_b0_no_tetanus", "§5.1, Fig 5.4", _no_tetanus_without_damping),
    Claim("m1_200g_smaller_ripple", "§5.1, Fig 5.3", _heavy_muscle),
    Claim("m2_max_velocity", "§4.3.2.2 ii", _m2_vmax),
    Claim("m2_ce_below_zero", "§5.2, Fig 5.19", _m2_below_zero),
    Claim("m3_m4_same_end_m4_later", "§5.4, Fig 5.22", _m3_m4),
    Claim("m4_20N_stretch_100mm", "§5.7, Fig 5.28", _m4_stretch),
    Claim("m7_20N_holds_length", "§5.7, Fig 5.28", _m7_holds),
    Claim("m5_spindle_lowers_saturation", "§5.5, Figs 5.24-5.25", _m5_spindle),
    Claim("m5_tissue_constant_length", "§5.5", _m5_tissue),
    Claim("m7_5N_ia_by_frequency", "§5.7, Figs 5.29-5.33", _m7_ia_5n),
    Claim("m7_25N_static_ia_same", "§5.7, Figs 5.37-5.39", _m7_ia_25n),
    Claim("m7_0N_spindle_se_below_zero", "§5.7, Fig 5.40", _m7_slack),
    Claim("m8_0N_no_ia_no_slack", "§5.8, Figs 5.42-5.44", _m8_stop),
    Claim("m8_40Hz_10N_continuous_stretch", "§5.8, Figs 5.45-5.47", _m8_stretch),
    Claim("m9_oscillation_period", "§5.9, Fig 5.48", _m9_period),
)

#: The m7 claim's pinned band: at 60 Hz Ia may reach this rate (Hz), and the spindle SE length
#: may exceed its 2 mm reference by this much (mm), and no more (`musclepipe tables --claims`
#: gives the measured values).
M7_60HZ_IA_MAX_HZ = 25.0
M7_60HZ_SE_EXCESS_MM = 0.1


def _m7_ia_5n_deviation(src: RunSource) -> Deviation:
    """Why ``m7_5N_ia_by_frequency`` fails, measured: Ia is as the thesis says at 20, 40, 80 and
    100 Hz; at 60 Hz and 5 N the muscle nearly balances the load and the stimulus ripple carries
    the spindle SE length a little above its 2 mm reference, so Ia fires intermittently, where
    the thesis's Fig. 5.31 shows zero.  Within the band only while that is the whole story."""
    mx = {f: float(src.frame(7, f, 5.0).ia_rate_hz.max()) for f in FREQUENCIES_HZ}
    df = src.frame(7, 60, 5.0)
    ref = 1e3 * df.attrs["musclepipe"]["parameters"]["reflex_reference_length"]  # d = 0 there (docs/spec.md §7)
    last = df.time_s > df.time_s.iloc[-1] - 1.0  # the last second: the held state
    ce = float(df.ce_length_mm[last].mean())
    se = df.spindle_se_length_mm[last].to_numpy()
    ia_last = df.ia_rate_hz[last].to_numpy()
    firing = float(np.mean(ia_last > 1e-9))
    peak_at = float(df.time_s.iloc[int(df.ia_rate_hz.to_numpy().argmax())])
    others = all(mx[f] < 1e-9 for f in (80, 100)) and all(mx[f] > 1.0 for f in (20, 40))
    excess = float(se.max()) - ref
    within = others and 0.0 < mx[60] <= M7_60HZ_IA_MAX_HZ and 0.0 < excess <= M7_60HZ_SE_EXCESS_MM
    reason = (f"at 60 Hz and 5 N the muscle nearly balances the load (CE {ce:.2f} mm, mean of the last second) and "
              f"the 60 Hz ripple carries the spindle SE length over {se.min():.3f}-{se.max():.3f} mm, "
              f"{excess:+.3f} mm past its {ref:g} mm reference, so Ia fires {100 * firing:.0f} % "
              f"of that second (at most {ia_last.max():.1f} Hz there; {mx[60]:.1f} Hz at the onset, "
              f"t = {peak_at:.3f} s) where the thesis's Fig. 5.31 shows zero; 20, 40, 80, 100 Hz "
              f"{'are' if others else 'are NOT'} as the thesis says (band: Ia <= {M7_60HZ_IA_MAX_HZ:g} Hz, "
              f"<= {M7_60HZ_SE_EXCESS_MM:g} mm past the reference)")
    return Deviation(within, reason)


#: Claims we do not reproduce but understand: name -> the check that measures why
#: (verdict ``known_deviation`` while it is ``within`` its band, else ``fail``).
KNOWN_DEVIATIONS: dict[str, Callable[[RunSource], Deviation]] = {
    "m7_5N_ia_by_frequency": _m7_ia_5n_deviation,
}
