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
    data = path.read_bytes()
    assert path.name == "fig_5_1.png" and data[:8] == PNG and len(data) > 20_000


@pytest.fixture(scope="module")
def quick_release(source):
    return draw_quick_release(source)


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


def test_quick_release_derivative_figures(quick_release):
    """Fig 5.61: d(total length)/dt of every other 100 Hz load from 0.99 to 1.2 s, against an
    independent run; Fig 5.62: the derivative method's points, one line per frequency."""
    lines = quick_release["5.61"].axes[0].get_lines()
    fmax = saturation_point(simulate(9, 100))
    assert len(lines) == len(LOAD_FRACTIONS[::2])
    for line, q in zip(lines, LOAD_FRACTIONS[::2]):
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


def test_quick_release_figures_are_written(tmp_path, source):
    paths = render_quick_release(tmp_path, source)
    assert [p.name for p in paths] == [f"fig_{n.replace('.', '_')}.png" for n in QUICK_RELEASE_FIGURES]
    assert all(p.read_bytes()[:8] == PNG for p in paths)
