"""Reproduced Tables 5.1-5.5 beside the thesis's, and the claims ledger, as Markdown: both read
from the sweep dataset (:class:`~musclepipe.analysis.runs.RunSource` over ``configs/thesis.toml``)."""

from __future__ import annotations

from musclepipe.analysis.claims import CLAIMS, CLAIMS_CONFIGS, KNOWN_DEVIATIONS as KNOWN_CLAIM_DEVIATIONS
from musclepipe.analysis.markdown import markdown_table, table_lines
from musclepipe.analysis.runs import THESIS_CONFIG, as_source
from musclepipe.model.thesis import KNOWN_DEVIATIONS, reference_tables
from musclepipe.numerics.quantities import ending_point, saturation_point

_Q = {"saturation_point": saturation_point, "ending_point": ending_point}

#: Verdict of a cell outside its tolerance but inside the pinned band of
#: :data:`musclepipe.model.thesis.KNOWN_DEVIATIONS` (explained there); beyond the band it is ``fail``.
KNOWN_DEVIATION = "known_deviation"
#: Verdicts that make ``musclepipe compare`` and ``musclepipe tables --claims`` exit non-zero.
FAILING = ("fail", "missing")


def compare_rows(lookup) -> list[dict]:
    """Every reference cell judged against ``lookup(model, frequency, quantity)`` -> (value, source)
    or (None, None) when no run provides it (verdict ``missing``)."""
    rows = []
    for r in reference_tables().itertuples():
        got, source = lookup(int(r.model), int(r.frequency_hz), r.quantity)
        known = KNOWN_DEVIATIONS.get((r.table, r.frequency_hz))
        reason = r.note
        if got is None:
            verdict, dev, reason = "missing", float("nan"), "no run with the thesis's parameters and protocol"
        else:
            dev = got - r.value
            if r.inconsistent:
                verdict = "inconsistent"
            else:
                verdict = "pass" if abs(dev) <= r.tolerance_abs else "fail"
                if verdict == "fail" and known is not None:
                    reason = known["reason"]
                    if 0.0 < known["sign"] * dev <= known["limit_pct"] / 100.0 * abs(r.value):
                        verdict = KNOWN_DEVIATION
        rows.append(dict(table=r.table, model=int(r.model), frequency_hz=int(r.frequency_hz), quantity=r.quantity,
                         unit=r.unit, thesis=r.value, reproduced=got, deviation_pct=100.0 * dev / r.value,
                         tolerance_pct=100.0 * r.tolerance_abs / abs(r.value), verdict=verdict, reason=reason,
                         source=source))
    return rows


def comparison_rows(source=None) -> list[dict]:
    """The comparison with the thesis's own runs (its parameters, protocol and duration), read from
    ``source``: a :class:`~musclepipe.analysis.runs.RunSource` or a data directory swept with
    ``configs/thesis.toml`` (default ``data``).  The same numbers as ``musclepipe compare``."""
    src = as_source(source, (THESIS_CONFIG,))

    def lookup(model, frequency, quantity):
        df = src.frame(model, frequency)
        return _Q[quantity](df), df.attrs["musclepipe"]["run_id"]

    return compare_rows(lookup)


def tables_markdown(source=None) -> str:
    """Tables 5.1-5.5 beside the thesis's (:func:`comparison_rows`) as a Markdown table."""
    return markdown_table(
        ["table", "model", "f (Hz)", "quantity", "thesis", "reproduced", "deviation", "tolerance", "verdict"],
        [(r["table"], r["model"], r["frequency_hz"], f"{r['quantity'].replace('_', ' ')} ({r['unit']})", f"{r['thesis']:g}",
          f"{r['reproduced']:.4f}", f"{r['deviation_pct']:+.3f} %", f"±{r['tolerance_pct']:.3f} %", r["verdict"])
         for r in comparison_rows(source)])


def claim_verdict(claim, src) -> dict:
    """One claim checked on ``src``: its verdict (``pass``; ``known_deviation`` when it fails the way
    :data:`musclepipe.analysis.claims.KNOWN_DEVIATIONS` measures and pins; else ``fail``) and the
    explanation (the measured reason of a known deviation, also when it left its band)."""
    v = claim.check(src)
    verdict, explanation = ("pass" if v.passed else "fail"), ""
    known = KNOWN_CLAIM_DEVIATIONS.get(claim.name)
    if not v.passed and known is not None:
        d = known(src)
        verdict = KNOWN_DEVIATION if d.within else "fail"
        explanation = d.reason if d.within else f"outside the pinned band of the deviation we understand: {d.reason}"
    return dict(name=claim.name, source=claim.source, expected=v.expected, measured=v.measured, tolerance=v.tolerance,
                verdict=verdict, explanation=explanation)


def claims_frame(source=None):
    """The claims ledger: name, source, expected, measured, tolerance, verdict (as
    :func:`claim_verdict`; ``fail`` rows are in :data:`FAILING`), explanation; each claim checked
    once on the runs of ``source`` (a RunSource or a data directory, default ``data``)."""
    import pandas as pd

    src = as_source(source, CLAIMS_CONFIGS)
    return pd.DataFrame([claim_verdict(c, src) for c in CLAIMS])


def claims_markdown(ledger=None) -> str:
    """The ledger (:func:`claims_frame`, computed from ``data`` when not given) as Markdown, with
    the explanation of each claim we do not reproduce."""
    ledger = claims_frame() if ledger is None else ledger
    lines = table_lines(["claim", "source", "expected", "measured", "tolerance", "verdict"],
                        [(c.name, c.source, c.expected, c.measured, c.tolerance, c.verdict) for c in ledger.itertuples()])
    notes = [f"- `{c.name}` {c.verdict}: {c.explanation or 'not explained'}." for c in ledger.itertuples()
             if c.verdict != "pass"]
    return "\n".join(lines + [""] + notes) + "\n"
