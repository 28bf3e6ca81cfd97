"""docs/spec.md §9's quantitative statements, each a named check (musclepipe.analysis.claims) with a tolerance,
and the ledger's verdicts and exit code, which are those of ``musclepipe compare``.

Each claim reads its runs from the session's swept dataset (tests/conftest.py). Every claim must
pass except the ones in KNOWN_DEVIATIONS, which must still fail, and fail the way their check
measures (inside its pinned band): if one starts passing, or drifts out of its band, the ledger
(and the README) are out of date.
"""

import dataclasses

import pandas as pd
import pytest
from typer.testing import CliRunner

from musclepipe.analysis import claims as claims_module
from musclepipe.analysis import tables
from musclepipe.analysis.claims import CLAIMS, KNOWN_DEVIATIONS
from musclepipe.cli.main import app


@pytest.mark.parametrize("claim", CLAIMS, ids=lambda c: c.name)
def test_claim(claim, source):
    v = claim.check(source)
    if claim.name in KNOWN_DEVIATIONS:
        assert not v.passed, f"{claim.name} now passes ({v.measured}); update KNOWN_DEVIATIONS"
        d = KNOWN_DEVIATIONS[claim.name](source)
        assert d.within, d.reason
    else:
        assert v.passed, f"{claim.name}: measured {v.measured}, expected {v.expected} ({v.tolerance})"


def test_known_deviations_are_claims():
    assert set(KNOWN_DEVIATIONS) <= {c.name for c in CLAIMS}


def test_m7_deviation_reason_is_measured(source):
    """The reason quotes the 60 Hz run's own numbers (recomputed here from the frame) and the
    other frequencies' Ia maxima are as the thesis says (Figs 5.29-5.33)."""
    df = source.frame(7, 60, 5.0)
    last = df[df.time_s > df.time_s.iloc[-1] - 1.0]
    reason = KNOWN_DEVIATIONS["m7_5N_ia_by_frequency"](source).reason
    assert f"CE {last.ce_length_mm.mean():.2f} mm" in reason
    # the peak said of "that second" is the last second's; the run's larger one is the onset's
    assert f"at most {last.ia_rate_hz.max():.1f} Hz there" in reason
    i = df.ia_rate_hz.idxmax()
    assert f"{df.ia_rate_hz[i]:.1f} Hz at the onset, t = {df.time_s[i]:.3f} s" in reason
    assert last.ia_rate_hz.max() < df.ia_rate_hz.max()
    assert f"{last.spindle_se_length_mm.min():.3f}-{last.spindle_se_length_mm.max():.3f} mm" in reason
    assert "are as the thesis says" in reason
    assert 0.0 < df.ia_rate_hz.max() and source.frame(7, 100, 5.0).ia_rate_hz.max() < 1e-9


def _ledger_cli(swept, tmp_path):
    csv = tmp_path / "claims.csv"
    r = CliRunner().invoke(app, ["tables", "--claims", "--data", str(swept), "--csv", str(csv)])
    return r, pd.read_csv(csv, keep_default_na=False).set_index("name")


def test_ledger_known_deviation_exits_0(swept, tmp_path):
    r, ledger = _ledger_cli(swept, tmp_path)
    assert r.exit_code == 0, r.output
    assert ledger.loc["m7_5N_ia_by_frequency", "verdict"] == tables.KNOWN_DEVIATION
    assert (ledger.drop(index=list(KNOWN_DEVIATIONS)).verdict == "pass").all()
    assert ledger.loc["m7_5N_ia_by_frequency", "explanation"].startswith("at 60 Hz and 5 N")
    assert "known_deviation: claim m7_5N_ia_by_frequency" in r.output


def test_ledger_exits_1_on_an_unexplained_failure(swept, tmp_path, monkeypatch):
    """A claim that fails with no deviation we understand: verdict fail, exit 1, one line on stderr."""
    def broken(src):
        return claims_module.Verdict("1 N", "2 N", "±0.01 N", False)

    claim = next(c for c in tables.CLAIMS if c.name == "m9_oscillation_period")
    monkeypatch.setattr(tables, "CLAIMS", tuple(dataclasses.replace(c, check=broken) if c is claim else c
                                                for c in tables.CLAIMS))
    r, ledger = _ledger_cli(swept, tmp_path)
    assert r.exit_code == 1
    assert ledger.loc["m9_oscillation_period", "verdict"] == "fail"
    assert "fail: claim m9_oscillation_period (§5.9, Fig 5.48): not explained" in r.output


def test_known_deviation_out_of_its_band_is_a_failure(swept, tmp_path, monkeypatch):
    """The m7 deviation is pinned: with a band its measured Ia exceeds, it is fail and exit 1."""
    monkeypatch.setattr(claims_module, "M7_60HZ_IA_MAX_HZ", 1.0)
    r, ledger = _ledger_cli(swept, tmp_path)
    assert r.exit_code == 1
    assert ledger.loc["m7_5N_ia_by_frequency", "verdict"] == "fail"
    assert ledger.loc["m7_5N_ia_by_frequency", "explanation"].startswith("outside the pinned band")
