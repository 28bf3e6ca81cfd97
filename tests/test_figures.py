"""The figures hold the data they claim to: every drawn line is read back from the matplotlib
figure and compared with an independent simulate() of the same run, the dashed thesis lines
with the thesis's printed values, the quick-release points with the loads and the implemented
fv.  The figures read their runs from the session's swept dataset (tests/conftest.py), so
these comparisons also show that the dataset holds simulate()'s bits.  A person looks at the PNGs; these checks fail if a figure draws the wrong run, column,
override or reference value."""

import numpy as np
import pytest

from musclepipe.analysis.figures import (
    FIGURES,
    QUICK_RELEASE_FIGURES,
    draw,
    draw_quick_release,
    render,
    render_quick_release,
)
from musclepipe.analysis.quickrelease import LOAD_FRACTIONS, THESIS_METHODS
from musclepipe.model.relations import fv
from musclepipe.numerics.quantities import saturation_point
from musclepipe.numerics.solve import simulate

PNG = b"\x89PNG\r\n\x1a\n"
#: The thesis's printed values (Tables 5.1, 5.2, 5.3, 5.5), by frequency.
THESIS = {
    5.1: {100: 13.78, 80: 12.85, 60: 11.43, 40: 9.05, 20: 4.53},
    5.2: {100: 21.62, 80: 22.86, 60: 24.75, 40: 27.93, 20: 33.96},
    5.3: {100: 13.73, 80: 12.79, 60: 11.38, 40: 8.99, 20: 4.5},
    5.5: {100: 7.77, 80: 6.08, 60: 3.69, 40: 1.38, 20: 0.18},
}


def _xy(line):
    return np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)


def test_figure_catalogue_covers_the_issue_list():
    """Figs 5.1, 5.2, 5.16-5.23, 5.28-5.34, 5.42-5.51 are in the catalogue; the quick-release
    fits 5.56-5.62 are drawn from the quick-release analysis."""
    numbers = {f.number for f in FIGURES}
    wanted = {"5.1", "5.2", *(f"5.{n}" for n in range(16, 24)), *(f"5.{n}" for n in range(28, 35)),
              *(f"5.{n}" for n in range(42, 52)), *(f"5.{n}" for n in range(56, 63))}
    assert wanted - numbers == set(QUICK_RELEASE_FIGURES)


@pytest.mark.parametrize("fig", FIGURES, ids=lambda f: f.number)
def test_each_catalogue_figure_draws_its_runs(fig, source):
    """In drawing order: per trace its run's column against time (bit for bit), the filtered
    velocity where asked, a dashed line at the thesis's value where the thesis prints one."""
    ax = draw(fig, source).axes[0]
    lines = list(ax.get_lines())
    for tr in fig.traces:
        df = simulate(tr.model, tr.frequency, tr.load, tr.duration, dict(tr.overrides), twitch=tr.twitch)
        line = lines.pop(0)
        x, y = _xy(line)
        assert line.get_label() == tr.label
        assert np.array_equal(x, df["time_s"].to_numpy()) and np.array_equal(y, df[fig.column].to_numpy())
        if fig.extra.get("filtered"):
            assert np.array_equal(_xy(lines.pop(0))[1], df["ce_velocity_filtered_cm_s"].to_numpy())
        if fig.thesis_table is not None and tr.frequency in THESIS[fig.thesis_table]:
            dashed = lines.pop(0)
            assert dashed.get_linestyle() == "--" and dashed.get_color() == line.get_color()
            assert np.all(_xy(dashed)[1] == THESIS[fig.thesis_table][tr.frequency])
    if fig.thesis_table is not None:  # the legend's entry for the dashed lines
        key = lines.pop(0)
        assert key.get_label() == f"thesis, Table {fig.thesis_table}" and len(key.get_xdata()) == 0
    assert lines == []
    assert fig.number in ax.get_title() and ax.get_ylabel() == fig.ylabel
    if fig.xlim:
        assert ax.get_xlim() == pytest.approx(fig.xlim)


def test_overrides_change_what_is_drawn(source):
    """Fig 5.3: the 200 g trace is the heavier muscle's run, not the default one drawn twice."""
    heavy, light = (_xy(line)[1] for line in draw(next(f for f in FIGURES if f.number == "5.3"), source).axes[0].get_lines())
    assert np.array_equal(light, simulate(1, 100)["se_force_N"].to_numpy())
    assert not np.array_equal(heavy, light)
    assert np.array_equal(heavy, simulate(1, 100, overrides={"muscle_mass": 0.2})["se_force_N"].to_numpy())


def test_render_writes_a_png(tmp_path, source):
    path = render(next(f for f in FIGURES if f.number == "5.1"), tmp_path, source)
    from matplotlib.image import imread

    assert path.name == "fig_5_1.png" and path.read_bytes()[:8] == PNG
    pixels = imread(path)[..., :3]
    assert pixels.shape == (462, 825, 3)  # 7.5 x 4.2 inches at 110 dpi
    colours = np.unique((pixels * 255).round().astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 50 and pixels.std() > 0.05  # not blank: lines, text, antialiasing
    line = np.array([0x1F, 0x77, 0xB4]) / 255  # the first trace's colour (matplotlib's C0)
    assert (np.abs(pixels - line).max(axis=-1) < 0.02).sum() > 500, "the trace is not drawn"


@pytest.fixture(scope="module")
def quick_release(source):
    return draw_quick_release(source)


@pytest.mark.slow
def test_quick_release_fits_hold_the_loads_and_the_implemented_fv(quick_release):
    """Figs 5.56-5.60: the implemented fv of each frequency on its own V0 (where its table reaches
    zero, as the methods are scored), one line per upper/middle method with a point per load at
    F/Fmax = the load fraction and V/Vmax peaking at 1, and the round trip's samples on the curve."""
    assert list(quick_release) == list(QUICK_RELEASE_FIGURES)
    for number, f in zip(("5.56", "5.57", "5.58", "5.59", "5.60"), (100, 80, 60, 40, 20)):
        lines = {line.get_label(): line for line in quick_release[number].axes[0].get_lines()}
        v0 = {100: 44.0, 80: 38.5, 60: 33.0, 40: 27.5, 20: 22.0}[f]  # cm/s, read off the thesis's tables
        x, y = _xy(lines.pop("implemented fv (on its own V0)"))
        assert np.allclose(y, fv(f, v0 * x) / fv(f, 0.0), rtol=0, atol=1e-9) and x.max() == 1.0
        assert abs(y[-1]) < 1e-9  # the curve reaches zero at V/Vmax = 1: its own table, not 44 cm/s
        vx, vy = _xy(lines.pop("round trip (true parameters)"))
        assert len(vx) > 1000
        assert np.sqrt(np.mean((vy - fv(f, v0 * vx) / fv(f, 0.0)) ** 2)) < 0.05
        assert sorted(lines) == sorted(m for m in THESIS_METHODS if m != "derivative")
        for method, line in lines.items():
            v, fnorm = _xy(line)
            assert np.allclose(fnorm, LOAD_FRACTIONS, rtol=0, atol=1e-5), (number, method)
            assert np.nanmax(v) == 1.0, (number, method)


@pytest.mark.slow
def test_quick_release_derivative_figures(quick_release):
    """Fig 5.61: d(total length)/dt of every 100 Hz load from 0.99 to 1.2 s, against an
    independent run; Fig 5.62: the derivative method's points, one line per frequency."""
    lines = quick_release["5.61"].axes[0].get_lines()
    fmax = saturation_point(simulate(9, 100))
    assert len(lines) == len(LOAD_FRACTIONS)
    for line, q in zip(lines, LOAD_FRACTIONS):
        df = simulate(9, 100, round(q * fmax, 6), 2.0)
        post = df[(df.time_s >= 0.99) & (df.time_s <= 1.2)]
        t, g = _xy(line)
        assert np.array_equal(t, post.time_s.to_numpy())
        assert np.allclose(g, np.gradient(post.total_length_mm.to_numpy(), t) / 10.0, rtol=1e-12, atol=0)
    lines = {line.get_label(): line for line in quick_release["5.62"].axes[0].get_lines()}
    lines.pop("implemented fv (on its own V0)")
    assert sorted(lines) == sorted(f"derivative method, {f} Hz" for f in (100, 80, 60, 40, 20))
    for line in lines.values():
        v, fnorm = _xy(line)
        assert np.allclose(fnorm, LOAD_FRACTIONS, rtol=0, atol=1e-5) and v.max() == 1.0


@pytest.mark.slow
def test_quick_release_figures_are_written(tmp_path, source):
    paths = render_quick_release(tmp_path, source)
    assert [p.name for p in paths] == [f"fig_{n.replace('.', '_')}.png" for n in QUICK_RELEASE_FIGURES]
    assert all(p.read_bytes()[:8] == PNG for p in paths)


def _analysis_import_graph() -> dict[str, set[str]]:
    """musclepipe.analysis module -> the analysis modules it imports, at module level or inside a
    function (tests/test_layers.py's parser); a package's name stands for its ``__init__``."""
    from test_layers import PACKAGE, imported_modules, module_name, root_exports

    paths = sorted((PACKAGE / "analysis").rglob("*.py"))
    names = {module_name(p) for p in paths}
    graph = {}
    for p in paths:
        name = module_name(p)
        targets = {t for _, t in imported_modules(p.read_text(), name, p.name == "__init__.py", root_exports())}
        # "from musclepipe.analysis.quickrelease import x": the package, or its submodule x
        graph[name] = {t if t in names else t.rpartition(".")[0] for t in targets} & names - {name}
    return graph


def test_the_analysis_modules_import_without_a_cycle():
    """captions and figures read the same runs (analysis.runs: Trace, trace_frame) and figures
    imports captions, never the other way: no cycle, function-level imports included.  A
    package and its own submodules (quickrelease/__init__ re-exporting them) are one node."""
    graph = _analysis_import_graph()
    # quickrelease's __init__ re-exports its submodules, which import each other through it: one package
    merged: dict[str, set[str]] = {}
    for node, targets in graph.items():
        key = "musclepipe.analysis.quickrelease" if node.startswith("musclepipe.analysis.quickrelease") else node
        merged.setdefault(key, set()).update(
            "musclepipe.analysis.quickrelease" if t.startswith("musclepipe.analysis.quickrelease") else t for t in targets)
        merged[key].discard(key)
    from test_layers import find_cycle  # its own test plants a cycle

    assert find_cycle(merged) is None, " -> ".join(find_cycle(merged))
    assert "musclepipe.analysis.figures" not in graph["musclepipe.analysis.captions"]


# ------------------------------------------------------------------ captions from what is drawn
#: The windows the captions name (the thesis's steady window is 0.1 s, §5.1; a quick release is
#: released at 1 s, the last held sample at 0.9999 s).
STEADY_S, RIPPLE_S, IA_S, SETTLED = 0.1, 0.3, 0.5, {"N": 0.05, "mm": 0.05}


def _mid(x, y, end, width=STEADY_S):
    w = (x > end - width + 1e-9) & (x <= end + 1e-9)
    return 0.5 * (y[w].max() + y[w].min())


def _drawn(fig, source):
    """(trace, x, y) of each trace's line as drawn (the thesis's dashed lines left out)."""
    lines = [ln for ln in draw(fig, source).axes[0].get_lines() if ln.get_linestyle() != "--" and len(ln.get_xdata())]
    by_label = {ln.get_label(): ln for ln in lines}
    return [(tr, *_xy(by_label[tr.label])) for tr in fig.traces], by_label


def _settling_expectations(drawn, unit):
    """What the caption must say of each run: its mid-ripple over the last steady window, and
    "settles" only where the window before it is within the tolerance, else "still ..."."""
    settled, moving = [], []
    for tr, x, y in drawn:
        end = 1.0 - 1e-4 if tr.model == 9 else x[-1]
        last, before = _mid(x, y, end), _mid(x, y, end - STEADY_S)
        if abs(last - before) <= SETTLED[unit]:
            settled.append(f"{last:.2f} {unit} ({tr.label}")
        else:
            moving.append(f"{tr.label} is still {'falling' if last < before else 'rising'}: {before:.2f} then "
                          f"{last:.2f} {unit}")
            moving.append(f"{y[-1]:.2f} {unit} at {x[-1]:g} s")
    return settled, moving


def _expected(fig, drawn, by_label) -> list[str]:
    """The caption's numbers, recomputed from the lines of the figure over the windows it names."""
    kind = {"5.1": "sat", "5.23": "sat", "5.50": "sat", "5.25": "sat", "5.5": "sat", "5.3": "ripple", "5.4": "ripple",
            "5.7": "twitch", "5.8": "twitch", "5.9": "twitch", "5.10": "twitch", "5.11": "velocity", "5.18": "velocity",
            "5.19": "below", "5.27": "spindle_force", "5.28": "stretch", "5.40": "spindle", "5.44": "spindle", "5.46": "spindle",
            "5.48": "release", "5.49": "release", "5.51": "release", "5.16": "end"}.get(fig.number)
    if kind is None:
        kind = "ia" if fig.column == "ia_rate_hz" else "ending"
    out = []
    for tr, x, y in drawn:
        if kind == "ripple":
            tail = y[x >= x[-1] - RIPPLE_S]
            out.append(f"{tail.max() - tail.min():.3g} N peak to peak ({tr.label})")
        elif kind == "twitch":
            out += ([f"peaks at {y.max():.2f} mm", f"ends at {y[-1]:.2f} mm"] if fig.column == "ce_length_mm"
                    else [f"peaks at {y.max():.2f} N", f"lowest value is {y.min():.3f} N"])
        elif kind == "velocity":
            out += [f"{y.max():.1f} cm/s shortening", f"{-y.min():.1f} cm/s lengthening"]
            if fig.extra.get("filtered"):
                out.append(f"the peak is {_xy(by_label['after the 500-tap filter'])[1].max():.1f} cm/s")
        elif kind == "ia":
            tail = y[x >= x[-1] - IA_S]
            out.append(f"{tail.mean():.1f} /s mean, {tail.max():.1f} /s peak ({tr.label})")
            if y.max() > tail.max():
                out.append(f"{y.max():.1f} /s at t = {x[y.argmax()]:.3f} s ({tr.label})")
        elif kind == "spindle":
            out.append(f"from {y.min():.2f} mm to {y.max():.2f} mm ({tr.label})")
        elif kind == "spindle_force":
            tail = y[x >= x[-1] - IA_S]
            out += [f"between {y.min():.3f} N and {y.max():.3f} N over the run",
                    f"between {tail.min():.3f} N and {tail.max():.3f} N over the last 0.5 s ({tr.label})"]
        elif kind == "stretch":
            out.append(f"{y.max() - 40:.1f} mm ({tr.label})")
        elif kind == "release":
            out.append(f"{y[x <= 1.0][-1]:.2f} -> {y.min():.2f} mm ({tr.label})")
        elif kind == "end":
            out.append(f"{y[-1]:.4g} N ({tr.label})")
        elif kind == "below" and tr.label.startswith("100"):
            out.append(f"the run's mean there is {y[x >= x[-1] - 1.0].mean():.1f} mm")
    if kind == "below":
        lows = [(y.min(), tr.label) for tr, x, y in drawn]
        out.append(f"lowest {min(lows)[0]:.1f} mm at {min(lows)[1]}")
        out.append(", ".join(label for low, label in lows if low < 0)[:6])
    if kind in ("sat", "ending"):
        settled, moving = _settling_expectations(drawn, "N" if kind == "sat" else "mm")
        out += settled + moving
    return out


@pytest.mark.parametrize("fig", FIGURES, ids=lambda f: f.number)
def test_each_caption_is_computed_from_the_lines_the_figure_draws(fig, source):
    from musclepipe.analysis.captions import caption

    drawn, by_label = _drawn(fig, source)
    text = caption(fig, source)
    for piece in _expected(fig, drawn, by_label):
        assert piece in text, (piece, text)
    if "still" in text:  # a run that is still moving is never said to settle
        assert "has not settled" in text or "Not settled" in text


def test_model_2s_ce_length_is_not_said_to_settle(source):
    """Figs 5.17, 5.20, 5.22: Model 2's CE length is still falling at the end of each run."""
    from musclepipe.analysis.captions import caption

    for number in ("5.17", "5.20", "5.22"):
        fig = next(f for f in FIGURES if f.number == number)
        text = caption(fig, source)
        label = next(tr.label for tr in fig.traces if tr.model == 2)
        assert f"{label} is still falling" in text, text
        assert f"({label})" not in text.split("Not settled")[0], text


def test_the_ia_captions_peak_over_the_last_half_second(source):
    """Figs 5.31-5.33: the peak the caption gives for the last 0.5 s is the largest rate drawn
    there, and the run's earlier, larger peak is named as the onset's, with its time."""
    from musclepipe.analysis.captions import caption

    for number in ("5.31", "5.32", "5.33"):
        fig = next(f for f in FIGURES if f.number == number)
        (tr, x, y), = _drawn(fig, source)[0]
        text = caption(fig, source)
        assert f"{y[x >= x[-1] - 0.5].max():.1f} /s peak" in text
        assert y.max() > y[x >= x[-1] - 0.5].max() and f"{y.max():.1f} /s at t = " in text.split("onset")[1]


@pytest.mark.slow
def test_fig_5_61_caption_counts_the_lines_it_draws(quick_release, source):
    from musclepipe.analysis.captions import quick_release_captions

    lines = quick_release["5.61"].axes[0].get_lines()
    lows = [(_xy(ln)[0][np.argmin(_xy(ln)[1])] - 1.0, _xy(ln)[1].min()) for ln in lines]
    text = quick_release_captions(source)["5.61"]
    assert f"over {len(lines)} loads" in text
    assert f"{1e3 * min(t for t, _ in lows):.0f}-{1e3 * max(t for t, _ in lows):.0f} ms" in text
    assert f"({min(v for _, v in lows):.1f} to {max(v for _, v in lows):.1f} cm/s" in text


def test_model_6_has_its_figure_and_report_section(tmp_path, source):
    """Fig 5.27 (§5.6): Model 6's spindle force, the only figure of its section in the thesis."""
    import pandas as pd

    from musclepipe.analysis.captions import captions_frame, section_model
    from musclepipe.analysis.report_parts import figure_sections

    fig = next(f for f in FIGURES if f.number == "5.27")
    assert section_model("5.27", FIGURES) == 6 and fig.column == "spindle_force_N"
    png = render(fig, tmp_path, source)
    caps = captions_frame([fig], source, quick_release=False)
    md, n = figure_sections({"5.27": png}, pd.DataFrame(caps), tmp_path)
    assert n == 1 and md[0] == "### Model 6: spindle, free"
    assert any(line.startswith("**Figure 1.** Model 6: force read from the spindle SE") for line in md)
