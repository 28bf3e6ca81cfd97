"""``musclepipe analyze`` and ``musclepipe compare`` (registered on the main app by
:mod:`musclepipe.cli.main`): the thesis sweep's points, and their comparison with Tables 5.1-5.5.
Bad input: one line ``error: ...``, exit 2, nothing written."""

from __future__ import annotations

from pathlib import Path

import typer

from musclepipe.cli.options import end_at_once
from musclepipe.cli.options import fail as _fail
from musclepipe.cli.tabular import Format, emit_table, format_option
from musclepipe.errors import MusclepipeError


def analyze(data: Path = typer.Option(..., "--data", "-d", help="data directory of `musclepipe sweep`")) -> None:
    """Saturation and ending points of every run in DIR -> DIR/processed/points.parquet."""
    from musclepipe.analysis.points import POINTS
    from musclepipe.analysis.points import points_table
    from musclepipe.cli.progress import busy
    from musclepipe.cli.sweep_commands import _check_data, os_error_line
    from musclepipe.cli.whole_data import heal_or_refuse

    _check_data(data)
    try:
        heal_or_refuse(data, "analyze")  # damaged files to DIR/quarantine, one line each; never a partial dataset
        with busy("analyze: reading the runs"):
            points = points_table(data)
    except OSError as exc:  # a full or read-only disk: the points file is written whole or not at all
        _fail(os_error_line(exc, "analyze"), 1)
    except MusclepipeError as exc:
        _fail(str(exc))
    typer.echo(f"analysed {points.num_rows} runs -> {data / POINTS}")
    end_at_once()  # the points file is written and closed


def compare(
    data: Path = typer.Option(..., "--data", "-d", help="data directory (after `musclepipe analyze`)"),
    out: Path = typer.Option(Path("reports/comparison.csv"), "--out", "-o", help="CSV to write"),
    fmt: Format = format_option(),
) -> None:
    """Compare the analysed runs with the thesis's Tables 5.1-5.5; exit 1 if a cell fails."""
    from musclepipe.analysis.points import POINTS
    from musclepipe.analysis.points import compare as _compare
    from musclepipe.analysis.tables import FAILING, KNOWN_DEVIATION
    from musclepipe.cli.progress import busy
    from musclepipe.cli.sweep_commands import _check_data, os_error_line
    from musclepipe.cli.whole_data import heal_or_refuse
    from musclepipe.pipeline.io import write_atomic

    _check_data(data)
    if out.is_dir():
        _fail(f"--out {str(out)!r} is a directory (give the CSV file to write)")
    try:
        heal_or_refuse(data, "compare")  # a partial dataset is refused; a damaged points file goes to DIR/quarantine
        if not (data / POINTS).exists():  # one line naming both steps, for a dataset never swept too
            _fail(f"compare: no points in {str(data)!r}: run `musclepipe sweep thesis --data {data}` (if not done) and "
                  f"`musclepipe analyze --data {data}` first")
        with busy("compare: reading the points"):
            rows = _compare(data)
        _check_complete(rows, data)
        write_atomic(out, lambda tmp: rows.to_csv(tmp, index=False))  # whole or not at all
    except OSError as exc:  # a full or read-only disk, or an unreadable points file
        _fail(os_error_line(exc, "compare"), 1)
    except MusclepipeError as exc:
        _fail(str(exc))
    cells = []
    for r in rows.itertuples():
        rep = "-" if r.reproduced is None or r.reproduced != r.reproduced else f"{r.reproduced:.4f}"
        cells.append((r.table, r.model, r.frequency_hz, f"{r.quantity} ({r.unit})", f"{r.thesis:g}", rep,
                      f"{r.deviation_pct:+.3f} %", f"±{r.tolerance_pct:.3f} %", r.verdict))
    emit_table("Zeren 2007, Tables 5.1-5.5: thesis vs reproduced", ("table", "model", "f (Hz)", "quantity", "thesis",
               "reproduced", "deviation", "tolerance", "verdict"), cells, fmt, width=140)
    bad = rows[rows.verdict.isin(FAILING)]
    for r in rows[rows.verdict.isin(FAILING + (KNOWN_DEVIATION,))].itertuples():
        typer.echo(f"{r.verdict}: Table {r.table}, {r.frequency_hz} Hz: {r.reason}", err=True)
    count = rows.verdict.value_counts()
    typer.echo(f"wrote {out}: {count.get('pass', 0)} pass, {len(bad)} fail/missing, "
               f"{count.get('inconsistent', 0)} inconsistent, {count.get(KNOWN_DEVIATION, 0)} known deviation")
    if len(bad):
        raise typer.Exit(1)


def _check_complete(rows, data: Path) -> None:
    """A comparison with cells no run provides is refused in one line naming what to run (exit 2,
    nothing written): a table of ``missing`` and ``nan %`` tells less than that line."""
    missing = rows[rows.verdict == "missing"]
    if len(missing):
        models = ",".join(str(m) for m in sorted(set(missing.model)))
        _fail(f"compare: {len(missing)} of {len(rows)} cells of Tables 5.1-5.5 have no thesis run in {str(data)!r} "
              f"(models {models}): run `musclepipe sweep thesis --data {data}` and `musclepipe analyze --data {data}` first")


def register(app: typer.Typer) -> None:
    app.command()(analyze)
    app.command()(compare)
