"""Captions of the re-drawn figures: what each shows, which thesis figure it redraws, and one
sentence computed from its runs on what to see (the report's "Figure N." lines).

:func:`caption` computes the sentence from the very runs the figure draws (the data directory,
never the simulator); :func:`captions_frame` does it for the whole catalogue, which
``musclepipe figures`` writes beside the PNGs as :data:`CAPTIONS_CSV` so that the report only
reads files.  Each sentence names the thesis's statement it checks where docs/spec.md §10 gives one.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from musclepipe.analysis.runs import RunSource, trace_frame
from musclepipe.model.parameters import resolve

#: Written by :func:`musclepipe.analysis.figures.render_all` beside the PNGs, read by the report.
CAPTIONS_CSV = "captions.csv"
#: The thesis's quick-release figures (drawn from the quick-release analysis, not the catalogue).
QUICK_RELEASE_SHOWS = {
    **{f"5.{56 + i}": f"Model 9: quick-release force-velocity points at {f} Hz from the thesis's upper- and "
                      "middle-point methods with their fits, against the implemented fv on its own V0 and the "
                      "round trip of the documented model (true parameters)" for i, f in enumerate((100, 80, 60, 40, 20))},
    "5.61": "Model 9: the output of the thesis's derivative block, d(total length)/dt after the release at 100 Hz",
    "5.62": "Model 9: force-velocity points from the maximum negative derivative, every frequency",
}
_UNITS = {"se_force_N": "N", "ce_length_mm": "mm", "ce_velocity_cm_s": "cm/s", "ia_rate_hz": "1/s",
          "spindle_se_length_mm": "mm", "total_length_mm": "mm"}


def _frames(fig, source: RunSource) -> list[tuple[str, pd.DataFrame]]:
    return [(tr.label, trace_frame(tr, source)) for tr in fig.traces]


def _tail(df: pd.DataFrame, seconds: float) -> pd.DataFrame:
    return df[df.time_s >= df.time_s.iloc[-1] - seconds]


def _list(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _min_ce_length(fig, runs) -> str:
    """Fig 5.19 (Model 2, ef = 0): the CE length passes below zero.  CE length is x2 - x1, a
    coordinate: Model 2 has no force-length relation (fl, which vanishes below 0.6 Lo), so the CE
    pulls at full strength however short it is, and with ef = 0 only the PE spring, compressed
    below its natural length, pushes back (docs/spec.md §1, §5).  The CE settles where k_pe (Lo_pe - L)
    balances its mean force: L = Lo_pe - mean F_ce / k_pe."""
    p = resolve(None)
    k, lo = p["pe_stiffness"], p["pe_rest_length"] * 1e3
    mins = [(label, df.ce_length_mm.min()) for label, df in runs]
    below = [label for label, m in mins if m < 0]
    f100 = next(df for label, df in runs if label.startswith("100"))
    tail = _tail(f100, 1.0)
    predicted = lo - tail.ce_force_N.mean() / k * 1e3
    lowest = min(mins, key=lambda lm: lm[1])
    return (f"The CE length goes below 0 mm at {_list(below) if below else 'no frequency'} (lowest {lowest[1]:.1f} mm "
            f"at {lowest[0]}): CE length is the coordinate x2 - x1, and Model 2 has no force-length relation to "
            f"weaken the CE as it shortens, so with ef = 0 N only the PE spring, compressed below its {lo:.0f} mm "
            f"natural length, pushes back; at 100 Hz the mean CE force of the last second, "
            f"{tail.ce_force_N.mean():.2f} N, over k_pe = {k:g} N/m predicts a resting length of {predicted:.1f} mm, "
            f"and the run's mean there is {tail.ce_length_mm.mean():.1f} mm.")


def _end_values(fig, runs) -> str:
    unit = _UNITS.get(fig.column, "")
    what = fig.ylabel.split(" (")[0]
    parts = [f"{df[fig.column].iloc[-1]:.4g} {unit} ({label})" for label, df in runs]
    return f"{what} at the end of the run: {_list(parts)}."


#: "Settled" means: the mid-ripple of the last steady window (thesis §5.1's ending and saturation
#: points, :data:`~musclepipe.numerics.quantities.WINDOW_S`) and of the window just before it
#: differ by at most this much (mm for a length, N for a force).  A caption says "settles" or
#: "levels off" only of a run that passes; of another it says which way it is still moving.
SETTLED_TOLERANCE = {"ce_length_mm": 0.05, "se_force_N": 0.05}


def settling(df: pd.DataFrame, column: str) -> tuple[float, float]:
    """(mid-ripple of the last steady window, of the window before it) of ``column``: the
    window ends at the end of the hold for a quick release (as the thesis's points), else at the run's end."""
    from musclepipe.numerics.quantities import WINDOW_S, hold_end, mid_ripple

    end = hold_end(df.attrs.get("musclepipe", {}))
    end = float(df.time_s.iloc[-1]) if end is None else end
    return mid_ripple(df, column, end), mid_ripple(df, column, end - WINDOW_S)


def _settled_parts(runs, column: str, unit: str, thesis=lambda label, df: "") -> tuple[list[str], list[str]]:
    """The runs' values, split into those that settled (:data:`SETTLED_TOLERANCE`) and those still moving."""
    from musclepipe.numerics.quantities import WINDOW_S

    done, moving = [], []
    for label, df in runs:
        last, before = settling(df, column)
        if not np.isfinite(last):
            moving.append(f"{label}: no steady window, {df[column].iloc[-1]:.2f} {unit} at the end")
        elif abs(last - before) <= SETTLED_TOLERANCE[column]:
            done.append(f"{last:.2f} {unit} ({label}{thesis(label, df)})")
        else:
            way = "falling" if last < before else "rising"
            moving.append(f"{label} is still {way}: {before:.2f} then {last:.2f} {unit} over the last two "
                          f"{WINDOW_S:g} s windows, {df[column].iloc[-1]:.2f} {unit} at "
                          f"{df.time_s.iloc[-1]:g} s")
    return done, moving


def _settled_sentence(what: str, verb: str, column: str, done: list[str], moving: list[str]) -> str:
    tol = SETTLED_TOLERANCE[column]
    unit = "mm" if column.endswith("_mm") else "N"
    out = []
    if done:
        out.append(f"{what} {verb} (mid-ripple of the last window, moving by at most {tol:g} {unit} from the "
                   f"window before): {_list(done)}.")
    if moving:
        out.append(f"{'Not settled' if done else what + ' has not settled'}: {'; '.join(moving)}.")
    return " ".join(out)


def _saturation(fig, runs) -> str:
    from musclepipe.model.thesis import reference_tables

    ref = reference_tables()

    def thesis(label, df):
        row = ref[(ref.table == fig.thesis_table) & (ref.frequency_hz == int(df.attrs["musclepipe"]["frequency_hz"]))]
        return f"; Table {fig.thesis_table}: {row.value.item():g} N" if len(row) else ""

    done, moving = _settled_parts(runs, "se_force_N", "N", thesis)
    return _settled_sentence("The force", "levels off at its saturation point", "se_force_N", done, moving)


def _ripple(fig, runs) -> str:
    parts = []
    for label, df in runs:
        t = _tail(df, 0.3)[fig.column]
        parts.append(f"{t.max() - t.min():.3g} N peak to peak ({label})")
    return f"Over the last 0.3 s the force ripples by {_list(parts)}."


def _twitch(fig, runs) -> str:
    label, df = runs[0]
    if fig.column == "ce_length_mm":
        return (f"After the single twitch the CE length peaks at {df.ce_length_mm.max():.2f} mm "
                f"(Lo 40 mm) and ends at {df.ce_length_mm.iloc[-1]:.2f} mm ({label} N s/m).")
    return (f"The SE force peaks at {df.se_force_N.max():.2f} N and its lowest value is {df.se_force_N.min():.3f} N "
            f"({'negative: the SE is briefly pushed' if df.se_force_N.min() < 0 else 'it never goes negative'}; "
            f"{label} N s/m).")


def _velocity(fig, runs) -> str:
    label, df = runs[0]
    v = df.ce_velocity_cm_s
    s = (f"The CE velocity peaks at {v.max():.1f} cm/s shortening and {-v.min():.1f} cm/s lengthening "
         f"(Vmax 44 cm/s)")
    if "ce_velocity_filtered_cm_s" in df:
        s += f"; after the filter the peak is {df.ce_velocity_filtered_cm_s.max():.1f} cm/s"
    return s + "."


def _ending(fig, runs) -> str:
    done, moving = _settled_parts(runs, "ce_length_mm", "mm")
    return _settled_sentence("The CE length", "settles at its ending point", "ce_length_mm", done, moving)


#: The window of the Ia captions: the end of the run, where the reflex has settled into its pattern.
IA_WINDOW_S = 0.5


def _ia(fig, runs) -> str:
    parts, onsets = [], []
    for label, df in runs:
        t = _tail(df, IA_WINDOW_S).ia_rate_hz
        parts.append(f"{t.mean():.1f} /s mean, {t.max():.1f} /s peak ({label})")
        i = int(df.ia_rate_hz.to_numpy().argmax())
        if df.ia_rate_hz.iloc[i] > t.max():
            onsets.append(f"{df.ia_rate_hz.iloc[i]:.1f} /s at t = {df.time_s.iloc[i]:.3f} s ({label})")
    onset = f"; earlier, at the onset, it peaks at {_list(onsets)}" if onsets else ""
    return (f"Ia firing over the last {IA_WINDOW_S:g} s: {_list(parts)}{onset}; zero means the spindle SE stays "
            "slack.")


def _spindle_se(fig, runs) -> str:
    label, df = runs[0]
    m = df.spindle_se_length_mm.min()
    return (f"The spindle SE length runs from {m:.2f} mm to {df.spindle_se_length_mm.max():.2f} mm ({label})"
            + (": below 0 mm, which the hard stop of Model 8 forbids." if m < 0 else "."))


def _spindle_force(fig, runs) -> str:
    """Fig 5.27 (Model 6): the thesis sees no buildup and calls the spindle's force unstable (§5.6)."""
    label, df = runs[0]
    tail = _tail(df, IA_WINDOW_S).spindle_force_N
    return (f"The force on the spindle SE stays between {df.spindle_force_N.min():.3f} N and "
            f"{df.spindle_force_N.max():.3f} N over the run and between {tail.min():.3f} N and {tail.max():.3f} N "
            f"over the last {IA_WINDOW_S:g} s ({label}); the thesis (§5.6) sees no buildup in it and calls it "
            f"unstable.")


def _stretch(fig, runs) -> str:
    parts = [f"{df.ce_length_mm.max() - 40:.1f} mm ({label})" for label, df in runs]
    return f"Pulled by ef = 20 N the CE stretches beyond its 40 mm by up to {_list(parts)}."


def _release(fig, runs) -> str:
    parts = []
    for label, df in runs:
        before = df.total_length_mm[df.time_s <= 1.0].iloc[-1]
        parts.append(f"{before:.2f} -> {df.total_length_mm.min():.2f} mm ({label})")
    return f"Released at 1 s the muscle shortens from its held length to its shortest: {_list(parts)}."


#: Figure number -> the function that writes its sentence (others: the signal's end values).
SENTENCES = {
    "5.1": _saturation, "5.23": _saturation, "5.50": _saturation, "5.3": _ripple, "5.4": _ripple, "5.25": _saturation,
    "5.5": _saturation, "5.6": _ending, "5.7": _twitch, "5.8": _twitch, "5.9": _twitch, "5.10": _twitch,
    "5.11": _velocity, "5.18": _velocity, "5.2": _ending, "5.17": _ending, "5.19": _min_ce_length,
    "5.20": _ending, "5.21": _ending, "5.22": _ending, "5.27": _spindle_force, "5.28": _stretch, "5.40": _spindle_se, "5.44": _spindle_se,
    "5.46": _spindle_se, "5.43": _ending, "5.47": _ending, "5.48": _release, "5.49": _release, "5.51": _release,
    **{n: _ia for n in ("5.29", "5.30", "5.31", "5.32", "5.33", "5.34", "5.37", "5.42", "5.45")},
}


def caption(fig, source: RunSource) -> str:
    """The computed sentence on what to see in catalogue figure ``fig``, from its runs."""
    return SENTENCES.get(fig.number, _end_values)(fig, _frames(fig, source))


def quick_release_captions(source: RunSource) -> dict[str, str]:
    """Figs 5.56-5.62: how far each method's points lie from the fv they should recover."""
    from musclepipe.analysis import quickrelease as qr
    from musclepipe.model.relations import VMAX_CM_S, fv

    runs = qr.thesis_runs(source)
    pts = qr.thesis_points(runs)
    out = {}

    def gap(g, f):
        return float(np.max(np.abs(g.f_norm - fv(f, VMAX_CM_S * g.v_norm) / fv(f, 0.0))))

    for i, f in enumerate((100, 80, 60, 40, 20)):
        sel = pts[(pts.frequency_hz == f) & pts.method.str.match("upper|middle")]
        gaps = sorted((gap(g, f), m) for m, g in sel.groupby("method"))
        out[f"5.{56 + i}"] = (f"The largest gap between a method's F/Fmax and the implemented fv at the same V/Vmax is "
                              f"{gaps[0][0]:.2f} ({gaps[0][1]}) to {gaps[-1][0]:.2f} ({gaps[-1][1]}) over its "
                              f"{len(gaps)} methods: the points are what a method measures, not the fv the model uses.")
    der = pts[pts.method == "derivative"]
    lows = np.array([(t[np.argmin(d)] - RELEASE_S, d.min()) for _, t, d in release_derivatives(runs)])
    out["5.61"] = (f"At 100 Hz the derivative reaches its most negative value {1e3 * lows[:, 0].min():.0f}-"
                   f"{1e3 * lows[:, 0].max():.0f} ms after the release ({lows[:, 1].min():.1f} to {lows[:, 1].max():.1f} "
                   f"cm/s over {len(lows)} loads); that minimum is the velocity the derivative method reads.")
    out["5.62"] = (f"The derivative method's largest gap to the implemented fv is "
                   f"{max(gap(g, f) for f, g in der.groupby('frequency_hz')):.2f} of Fmax over "
                   f"{der.frequency_hz.nunique()} frequencies.")
    return out


#: Fig 5.61's window: from just before the release at 1 s to 0.2 s after it, at 100 Hz.
RELEASE_S, DERIVATIVE_WINDOW_S, DERIVATIVE_FREQUENCY_HZ = 1.0, (0.99, 1.2), 100


def release_derivatives(runs) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """What Fig 5.61 plots, one curve per 100 Hz thesis-protocol run (every load): (load in N,
    time in s, d(total length)/dt in cm/s over :data:`DERIVATIVE_WINDOW_S`).  The figure draws these
    and its caption reads them, so the caption's count and numbers are those of the plotted lines."""
    out = []
    lo, hi = DERIVATIVE_WINDOW_S
    for r in (r for r in runs if r.frequency == DERIVATIVE_FREQUENCY_HZ):
        post = r.frame[(r.frame.time_s >= lo) & (r.frame.time_s <= hi)]
        t = post.time_s.to_numpy()
        out.append((float(r.load), t, np.gradient(post.total_length_mm.to_numpy(), t) / 10.0))
    return out


def section_model(number: str, figures) -> int:
    """The model whose section a figure belongs in: the highest model it draws (a comparison
    figure, like Fig 5.20 of Models 1-3, belongs with the model it introduces), 9 for 5.56-5.62."""
    fig = next((f for f in figures if f.number == number), None)
    return 9 if fig is None else max(tr.model for tr in fig.traces)


def captions_frame(figures, source: RunSource, quick_release: bool = True) -> pd.DataFrame:
    """One row per figure: number, model (its section), shows, sentence."""
    rows = [{"number": f.number, "model": section_model(f.number, figures), "shows": f.title,
             "sentence": caption(f, source)} for f in figures]
    if quick_release:
        qr = quick_release_captions(source)
        rows += [{"number": n, "model": 9, "shows": QUICK_RELEASE_SHOWS[n], "sentence": s} for n, s in qr.items()]
    return pd.DataFrame(rows)
