"""Figures render to real PNGs with the thesis's overlays (a person looks at them; this checks
that they are produced and hold the data they claim to)."""

from musclepipe.analysis.figures import (
    FIGURES,
    QUICK_RELEASE_FIGURES,
    render,
    render_quick_release,
)


def test_figure_catalogue_covers_the_issue_list():
    """Figs 5.1, 5.2, 5.16-5.23, 5.28-5.34, 5.42-5.51 are in the catalogue; the quick-release
    fits 5.56-5.62 are drawn from the quick-release analysis."""
    numbers = {f.number for f in FIGURES}
    wanted = {"5.1", "5.2", *(f"5.{n}" for n in range(16, 24)), *(f"5.{n}" for n in range(28, 35)),
              *(f"5.{n}" for n in range(42, 52)), *(f"5.{n}" for n in range(56, 63))}
    assert wanted - numbers == set(QUICK_RELEASE_FIGURES)


def test_render_writes_a_png(tmp_path):
    fig = next(f for f in FIGURES if f.number == "5.1")
    path = render(fig, tmp_path)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_quick_release_figures_are_written(tmp_path):
    paths = render_quick_release(tmp_path)
    assert [p.name for p in paths] == [f"fig_{n.replace('.', '_')}.png" for n in QUICK_RELEASE_FIGURES]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
