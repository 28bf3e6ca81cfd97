"""The claims ledger's verdicts and exit code, as ``musclepipe compare`` gives them for the tables."""

from __future__ import annotations

import typer

from musclepipe.analysis.tables import FAILING, KNOWN_DEVIATION


def claims_exit(ledger) -> None:
    """One stderr line per claim that is not ``pass`` (its verdict and measured reason), a count,
    and exit 1 when a claim fails (verdict in :data:`~musclepipe.analysis.tables.FAILING`)."""
    for r in ledger[ledger.verdict != "pass"].itertuples():
        typer.echo(f"{r.verdict}: claim {r.name} ({r.source}): {r.explanation or 'not explained'}", err=True)
    count = ledger.verdict.value_counts()
    bad = int(ledger.verdict.isin(FAILING).sum())
    typer.echo(f"claims: {count.get('pass', 0)} pass, {bad} fail, {count.get(KNOWN_DEVIATION, 0)} known deviation",
               err=True)
    if bad:
        raise typer.Exit(1)
