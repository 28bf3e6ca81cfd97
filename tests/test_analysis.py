"""`musclepipe analyze` and `compare`: from a real sweep dataset to the judged Tables 5.1-5.5."""

import pandas as pd
import pytest
from conftest import cli_in_process

from musclepipe.analysis.tables import _Q, compare_rows, comparison_rows
from musclepipe.numerics.solve import simulate

def _cli(*args):
    return cli_in_process(*args)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    d = tmp_path_factory.mktemp("data")
    r = _cli("sweep", "configs/thesis.toml", "models=1,5,9", "--data", str(d), "--jobs", "2")
    assert r.returncode == 0, r.stderr
    r = _cli("analyze", "--data", str(d))
    assert r.returncode == 0, r.stderr
    return d


@pytest.mark.slow
def test_compare_judges_every_cell_and_pins_the_known_deviation(data, tmp_path):
    out = tmp_path / "comparison.csv"
    r = _cli("compare", "--data", str(data), "--out", str(out))
    rows = pd.read_csv(out, keep_default_na=False)
    for col in ("table", "model", "frequency_hz", "quantity", "thesis", "reproduced", "deviation_pct",
                "tolerance_pct", "verdict"):
        assert col in rows.columns
    assert len(rows) == 25
    verdicts = dict(zip(zip(rows.table, rows.frequency_hz), rows.verdict))
    assert verdicts.pop((5.4, 80)) == "inconsistent"
    # -0.305 % against 0.300 %, pinned in musclepipe/thesis.py: judged, explained, not passed
    assert verdicts.pop((5.5, 60)) == "known_deviation"
    assert set(verdicts.values()) == {"pass"}
    assert r.returncode == 0, r.stderr
    assert "known_deviation: Table 5.5, 60 Hz" in r.stderr and "23 pass, 0 fail/missing" in r.stdout


@pytest.mark.slow
def test_dataset_path_agrees_with_fresh_runs(data):
    from musclepipe.analysis.points import compare

    via_data = compare(data)
    direct = pd.DataFrame(compare_rows(lambda m, f, q: (_Q[q](simulate(m, f)), "simulate")))
    assert (via_data.reproduced.to_numpy() == direct.reproduced.to_numpy()).all()  # same runs, same bits
    # `musclepipe tables` reads the same runs' files
    assert (pd.DataFrame(comparison_rows(data)).reproduced.to_numpy() == direct.reproduced.to_numpy()).all()


def test_cells_without_a_thesis_run_are_missing(tmp_path):
    d = tmp_path / "d"
    assert _cli("sweep", "configs/thesis.toml", "models=1", "frequencies=100", "--data", str(d)).returncode == 0
    assert _cli("analyze", "--data", str(d)).returncode == 0
    from musclepipe.analysis.points import compare

    rows = compare(d)
    assert (rows.verdict == "missing").sum() == 23 and (rows.verdict == "pass").sum() == 2
    # the command: one line naming what to run, exit 2, nothing written
    r = _cli("compare", "--data", str(d), "--out", str(tmp_path / "c.csv"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "23 of 25 cells" in r.stderr and f"musclepipe sweep thesis --data {d}" in r.stderr
    assert not (tmp_path / "c.csv").exists()


def test_compare_before_analyze_is_a_one_line_error(tmp_path):
    r = _cli("compare", "--data", str(tmp_path))
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "musclepipe analyze" in r.stderr


@pytest.mark.parametrize("value, verdict", [(3.6788, "known_deviation"), (3.6780, "fail"), (3.6890, "pass"),
                                            (3.7012, "fail")])
def test_known_deviation_band_turns_into_fail_when_the_number_drifts(value, verdict):
    """Table 5.5 at 60 Hz: pinned at -0.305 % (band -0.31 %); drift beyond it, or to the other side, fails."""
    from musclepipe.analysis.tables import compare_rows
    from musclepipe.model.thesis import reference_tables

    ref = reference_tables().set_index(["table", "frequency_hz"])

    def lookup(model, frequency, quantity):
        if (model, frequency) == (9, 60):
            return value, "test"
        return float(ref.loc[(ref.model == model) & (ref.index.get_level_values(1) == frequency)
                             & (ref.quantity == quantity), "value"].iloc[0]), "test"

    rows = {(r["table"], r["frequency_hz"]): r["verdict"] for r in compare_rows(lookup)}
    assert rows[(5.5, 60)] == verdict
