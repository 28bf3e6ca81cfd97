"""Tables 5.1-5.5 of the thesis (docs/spec.md §9), within the tolerances of musclepipe/model/data/thesis_tables.csv.

Tables 5.1, 5.2, 5.5: 0.3 %; 5.3, 5.4: 1.5 % (or half a unit of the last printed digit where
that is larger).  The 80 Hz cell of Table 5.4 is asserted to contradict the isometric identity.
"""

import pytest

import musclepipe as mp
from musclepipe.model.thesis import KNOWN_DEVIATIONS, reference_tables

REF = reference_tables()
QUANTITY = {"saturation_point": mp.saturation_point, "ending_point": mp.ending_point}


def _reproduced(run, row):
    return QUANTITY[row.quantity](run(int(row.model), int(row.frequency_hz)))


@pytest.mark.parametrize("row", [r for r in REF.itertuples() if not r.inconsistent],
                         ids=lambda r: f"T{r.table}-{r.frequency_hz}Hz")
def test_table_cell(run, row):
    got = _reproduced(run, row)
    known = KNOWN_DEVIATIONS.get((row.table, row.frequency_hz))
    if known is None:
        assert abs(got - row.value) <= row.tolerance_abs, (row.table, row.frequency_hz, got, row.value)
    else:  # reported as a fail in the comparison; must not drift further
        assert row.tolerance_abs < known["sign"] * (got - row.value) <= known["limit_pct"] / 100 * abs(row.value)


def test_table_5_4_80hz_is_inconsistent_not_fitted(run):
    """The thesis's 22.09 mm breaks end = Lo - 2 sat/kse by 0.86 mm; ours obeys it."""
    sat_thesis = REF[(REF.table == 5.3) & (REF.frequency_hz == 80)].value.item()
    cell = REF[(REF.table == 5.4) & (REF.frequency_hz == 80)].iloc[0]
    identity = 40.0 - 2.0 * sat_thesis / 1.5
    assert abs(cell.value - identity) > 0.8  # the thesis's cell: inconsistent
    others = REF[(REF.table == 5.4) & (REF.frequency_hz != 80)]
    for r in others.itertuples():  # every other cell obeys it to <= 0.1 mm
        sat = REF[(REF.table == 5.3) & (REF.frequency_hz == r.frequency_hz)].value.item()
        assert abs(r.value - (40.0 - 2.0 * sat / 1.5)) <= 0.1
    got = mp.ending_point(run(5, 80))
    assert abs(got - cell.value) > cell.tolerance_abs  # we do not reproduce the typo
    assert abs(got - identity) < 0.1  # we reproduce what the geometry implies


@pytest.mark.parametrize("model", [1, 5])
@pytest.mark.parametrize("frequency", mp.FREQUENCIES_HZ)
def test_isometric_identity(run, model, frequency):
    """Both ends fixed: CE = 50 mm - two tendons, so end = Lo - 2 sat / kse (mid-ripple)."""
    df = run(model, frequency)
    sat, end = mp.saturation_point(df), mp.ending_point(df)
    assert abs(end - (40.0 - 2.0 * sat / 1.5)) < 5e-3  # mm; the ripple asymmetry is ~1e-3 mm


def test_gain_finding_9_81e_3_is_uniformly_low(run):
    """docs/spec.md §2: with 9.81e-3 N/g every Table 5.1 cell comes out ~1.9 % low; with 0.01 within 0.3 %."""
    for r in REF[REF.table == 5.1].itertuples():
        low = mp.saturation_point(run(1, int(r.frequency_hz), overrides=(("newtons_per_gram", 9.81e-3),)))
        assert -0.021 < low / r.value - 1.0 < -0.017


def test_tables_claims_csv_checks_each_claim_once_and_both_files_agree(swept, tmp_path, monkeypatch):
    """`musclepipe tables --claims --csv` (the Makefile's claims step) reads the swept runs and
    checks every claim once; the Markdown and the CSV hold the same verdicts."""
    import dataclasses

    import pandas as pd
    from typer.testing import CliRunner

    from musclepipe.analysis import tables
    from musclepipe.cli.main import app

    calls = []

    def counted(c):
        return dataclasses.replace(c, check=lambda src, c=c: calls.append(c.name) or c.check(src))

    monkeypatch.setattr(tables, "CLAIMS", tuple(counted(c) for c in tables.CLAIMS))
    csv, md = tmp_path / "claims.csv", tmp_path / "claims.md"
    r = CliRunner().invoke(app, ["tables", "--claims", "--data", str(swept), "--out", str(md), "--csv", str(csv)])
    assert r.exit_code == 0, r.output
    assert sorted(calls) == sorted(c.name for c in tables.CLAIMS)  # once each
    ledger = pd.read_csv(csv, keep_default_na=False)
    for row in ledger.itertuples():
        assert f"| {row.name} | {row.source} | {row.expected} | {row.measured} | {row.tolerance} | {row.verdict} |" \
            in md.read_text()


def test_tables_from_the_dataset_are_the_fresh_runs_numbers(swept, run):
    from typer.testing import CliRunner

    from musclepipe.cli.main import app

    r = CliRunner().invoke(app, ["tables", "--data", str(swept)])
    assert r.exit_code == 0, r.output
    row = REF[(REF.table == 5.1) & (REF.frequency_hz == 100)].iloc[0]
    assert f"| 5.1 | 1 | 100 | saturation point (N) | 13.78 | {mp.saturation_point(run(1, 100)):.4f} |" in r.output
    assert r.output.count("| 5.") == len(REF) and row.value == 13.78
