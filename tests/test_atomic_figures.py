"""Every file a command writes is whole or absent, figures included.

``figures --out`` on a read-only or full disk is one line, exit 1, and leaves no 0-byte PNG: a
figure goes through :func:`musclepipe.pipeline.io.save_figure` (a temporary name, then a
rename).  The disk is a real tiny tmpfs, filled up or mounted read-only (tests/test_integrity.py's
``full_disk``).
"""

from __future__ import annotations

import pytest
from test_integrity import assert_exit, full_disk, invoke, leftovers


def a_figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6), dpi=100)
    ax.plot(range(1000), [i * i for i in range(1000)])  # ~30 kB of PNG: more than the disk has
    return fig


@pytest.mark.parametrize("readonly", [False, True])
def test_a_figure_on_a_full_or_read_only_disk_leaves_nothing(tmp_path, monkeypatch, readonly):
    from musclepipe.analysis.figures import _save
    from musclepipe.pipeline.io import WriteFailed

    out = tmp_path / "figs"
    with full_disk(out, monkeypatch, readonly):
        with pytest.raises(WriteFailed) as e:
            _save(a_figure(), out, "5.1")
        assert "fig_5_1.png" in str(e.value)
        assert leftovers(out) == []  # no 0-byte fig_5_1.png, no temporary file
    path = _save(a_figure(), out, "5.1")  # room again: written whole
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("readonly", [False, True])
def test_figures_out_on_a_full_or_read_only_disk_is_one_line(tmp_path, monkeypatch, readonly):
    """The command's handling of that error (the figures drawn from a stand-in, not a sweep)."""
    import musclepipe.analysis.figures as figures

    def render_all(out_dir, source=None, progress=None):
        return [figures._save(a_figure(), out_dir, "5.1")]

    monkeypatch.setattr(figures, "render_all", render_all)
    out = tmp_path / "figs"
    with full_disk(out, monkeypatch, readonly):
        r = invoke("figures", "--out", out, "--data", tmp_path)
        assert_exit(r, 1)
        (line,) = r.stderr.splitlines()
        assert line.startswith("error: figures: cannot write ") and "fig_5_1.png" in line, line
        assert ("Read-only file system" if readonly else "No space left on device") in line
        assert leftovers(out) == []
