"""Reproduced Tables 5.1-5.5 beside the thesis's, and the claims ledger, as Markdown."""

from __future__ import annotations

from .claims import CLAIMS, KNOWN_FAILURES
from .quantities import ending_point, saturation_point
from .solve import simulate
from .thesis import reference_tables

_Q = {"saturation_point": saturation_point, "ending_point": ending_point}


def comparison_rows() -> list[dict]:
    rows = []
    cache: dict = {}
    for r in reference_tables().itertuples():
        key = (int(r.model), int(r.frequency_hz))
        if key not in cache:
            cache[key] = simulate(*key)
        got = _Q[r.quantity](cache[key])
        dev = got - r.value
        if r.inconsistent:
            verdict = "inconsistent"
        else:
            verdict = "pass" if abs(dev) <= r.tolerance_abs else "fail"
        rows.append(dict(table=r.table, model=int(r.model), frequency_hz=int(r.frequency_hz), quantity=r.quantity,
                         unit=r.unit, thesis=r.value, reproduced=got, deviation_pct=100.0 * dev / r.value,
                         tolerance_pct=100.0 * r.tolerance_abs / abs(r.value), verdict=verdict, note=r.note))
    return rows


def tables_markdown() -> str:
    lines = ["| table | model | f (Hz) | quantity | thesis | reproduced | deviation | tolerance | verdict |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in comparison_rows():
        lines.append(f"| {r['table']} | {r['model']} | {r['frequency_hz']} | {r['quantity'].replace('_', ' ')} ({r['unit']}) "
                     f"| {r['thesis']:g} | {r['reproduced']:.4f} | {r['deviation_pct']:+.3f} % "
                     f"| ±{r['tolerance_pct']:.3f} % | {r['verdict']} |")
    return "\n".join(lines) + "\n"


def claims_markdown() -> str:
    lines = ["| claim | source | expected | measured | tolerance | verdict |", "|---|---|---|---|---|---|"]
    notes = []
    for c in CLAIMS:
        v = c.check()
        verdict = "pass" if v.passed else "fail"
        lines.append(f"| {c.name} | {c.source} | {v.expected} | {v.measured} | {v.tolerance} | {verdict} |")
        if c.name in KNOWN_FAILURES:
            notes.append(f"- `{c.name}` fails: {KNOWN_FAILURES[c.name]}.")
    return "\n".join(lines + [""] + notes) + "\n"
