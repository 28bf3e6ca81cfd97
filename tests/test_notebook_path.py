"""The Python path a notebook takes -- the package docstring's example (run as a
doctest), ``help(musclepipe)`` that reads as a guide, ``mp.sweep``, ``mp.plot``, one-line errors
for a missing column, and examples/parameter_study.ipynb executed with nbclient."""

from __future__ import annotations

import doctest
import pydoc
import subprocess
import sys
from pathlib import Path

import matplotlib
import pandas as pd
import pytest

import musclepipe as mp

matplotlib.use("Agg")
NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "parameter_study.ipynb"


def test_the_package_docstring_example_runs():
    result = doctest.testmod(mp, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 8 and result.failed == 0


def test_help_reads_as_a_guide_not_as_dataclass_boilerplate():
    text = pydoc.render_doc(mp, renderer=pydoc.plaintext)
    assert len(text.splitlines()) < 250  # not every dataclass's and enum's generated methods
    assert ">>> df = mp.simulate(" in text and "simulate_batch(" in text and "__dataclass_fields__" not in text
    # the lazy loading is the module type's business, not a page of the API
    assert "__getattr__" not in text and "__dir__" not in text and "PEP 562" not in text
    assert "_Package" not in text and "importlib" not in text


def test_sweep_is_an_attribute_without_importing_the_pipeline_first():
    code = "import musclepipe as mp; print(mp.sweep.__module__, callable(mp.sweep))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.split() == ["musclepipe.pipeline.sweep", "True"], r.stderr


def test_sweep_runs_a_config_table_with_overrides(tmp_path):
    table = {"name": "nb", "models": 4, "frequencies": 100, "loads": [5.0], "duration": 0.2}
    s = mp.sweep(table, tmp_path, ["se_stiffness=1500,3N/mm"], jobs=1)
    assert s.ok and s.computed == 2
    rows = pd.read_parquet(tmp_path / "summary").sort_values("se_stiffness")
    assert rows.se_stiffness.tolist() == [1500.0, 3000.0]
    alone = mp.simulate(4, 100, 5.0, 0.2, {"se_stiffness": 3000.0})
    assert rows.saturation_point_N.iloc[1] == mp.saturation_point(alone)


def test_plot_draws_the_usual_panels_one_colour_per_run_with_a_legend():
    frames = [mp.simulate(4, 100, 5.0, 0.2, {"se_stiffness": k}) for k in (1500.0, 3000.0)]
    fig = mp.plot(frames)
    axes = fig.get_axes()
    assert [a.get_ylabel().split(" (")[0] for a in axes] == ["SE force", "length", "CE velocity, filtered"]
    force = axes[0].get_lines()
    assert len(force) == 2 and force[0].get_color() != force[1].get_color()
    assert (force[1].get_ydata() == frames[1].se_force_N.to_numpy()).all()
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == [
        "model 4, 100 Hz, 5 N, se_stiffness=1500", "model 4, 100 Hz, 5 N, se_stiffness=3000"]
    reflex = mp.plot(mp.simulate(7, 100, 5.0, 0.2))  # Ia only where the model has the reflex
    assert reflex.get_axes()[-1].get_ylabel() == "Ia rate (Hz)"


@pytest.mark.parametrize("call,needle", [
    (lambda df: mp.plot(df), "needs column 'ce_length_mm'"),
    (lambda df: mp.plot(df, panels=["forces"]), "panel 'forces' is not one of"),
    (lambda df: mp.ending_point(df), "the ending point needs column 'ce_length_mm'"),
])
def test_a_missing_column_or_panel_is_one_input_error_line(call, needle):
    df = mp.simulate(1, 100, 0.0, 0.2, columns=["se_force_N"])
    with pytest.raises(mp.InputError, match=needle) as info:
        call(df)
    assert "\n" not in str(info.value)


def _text_outputs(nb) -> list[str]:
    return ["".join(o.get("text", "") + o.get("data", {}).get("text/plain", "") for o in c.get("outputs", [])
                    if o.output_type != "display_data")
            for c in nb.cells if c.cell_type == "code"]


@pytest.mark.slow
def test_the_parameter_study_notebook_runs_and_shows_its_results():
    """Executed with nbclient (in .[test]): no error, the plots, and the tables it ships with are
    the ones it computes (its outputs are stored, so a reader sees them without running it)."""
    import nbformat
    from nbclient import NotebookClient

    stored = nbformat.read(NOTEBOOK, as_version=4)
    assert all(c.get("outputs") for c in stored.cells if c.cell_type == "code")  # shipped with its outputs
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert len(nb.cells) <= 12  # kept small
    NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOK.parent)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs)  # the plot
    text = "".join(o.get("text", "") + o.get("data", {}).get("text/plain", "") for o in outputs)
    assert "saturation_point_N" in text and "se_stiffness" in text
    assert _text_outputs(nb) == _text_outputs(stored)  # the stored tables are today's numbers


def test_the_notebook_says_the_pe_not_fl_raises_model_1s_force():
    """Model 1 has no fl, so the rise of the force with tendon stiffness is the PE's: the
    notebook's physics, checked on the runs it makes (not on its prose)."""
    import nbformat

    text = " ".join(c.source for c in nbformat.read(NOTEBOOK, as_version=4).cells if c.cell_type == "markdown")
    assert "the cause is the parallel elastic element (PE), not the force-length relation" in text
    assert "jupyter lab examples" not in text and "pip install jupyterlab" in text
    assert mp.get_model(1).fl is False
    k_pe = next(p.value for p in mp.THESIS if p.name == "pe_stiffness")
    residuals, se, pe = [], [], []
    for k in (500, 1500, 6000):
        df = mp.simulate(1, 100, overrides={"se_stiffness": k})
        assert (df.fl_factor == 1.0).all()
        last = df[df.time_s > df.time_s.iloc[-1] - 0.1]
        push = k_pe * (40.0 - last.ce_length_mm).mean() / 1e3
        se.append(last.se_force_N.mean())
        pe.append(push)
        residuals.append(last.se_force_N.mean() + push - last.ce_force_N.mean())
    assert max(abs(r) for r in residuals) < 0.1 and max(residuals) - min(residuals) < 0.01
    assert se[-1] - se[0] > 5.0 and abs((se[-1] - se[0]) + (pe[-1] - pe[0])) < 0.01
