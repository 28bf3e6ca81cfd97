"""``musclepipe export --data DIR --run RUN_ID --out x.mat|x.csv|x.parquet``: one run of a sweep as
a file for MATLAB, a spreadsheet or pandas (:mod:`musclepipe.pipeline.export`).

RUN_ID is a run's id (``musclepipe sweep --dry-run --data DIR`` and ``status -v`` list them), or a
prefix of one that only one run has.  A run whose sweep kept summaries only
(``output.traces = false``) has no samples to export: one line says so.  Like ``run --out``, the
file is written to a temporary name and renamed (whole or not at all), and its folder must exist.
"""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from musclepipe.errors import InputError, MusclepipeError


def find_run(data: Path, run: str) -> str:
    """The full id of the traced run ``run`` (an id or a unique prefix) in ``data``, or one line."""
    from musclepipe.pipeline.store import complete_ids, failed_ids
    from musclepipe.pipeline.summaries import summarised_ids

    if not data.is_dir():
        raise InputError(f"--data {str(data)!r} is not a directory")
    traced = complete_ids(data)
    hits = [i for i in traced if i.startswith(run)]
    if len(hits) == 1:
        return hits[0]
    if len(hits) > 1:
        raise InputError(f"--run {run!r} is the start of {len(hits)} runs' ids ({', '.join(sorted(hits)[:3])}, ...): give more of it")
    if any(i.startswith(run) for i in summarised_ids(data)):
        raise InputError(f"run {run!r} in {data} has a summary row only: its sweep kept no samples "
                         "(output.traces = false); run it again with traces, or `musclepipe run` it")
    if any(i.startswith(run) for i in failed_ids(data)):
        raise InputError(f"run {run!r} in {data} failed: it has no samples (musclepipe status --data {data} -v says why)")
    raise InputError(f"no run {run!r} in {data} (musclepipe status --data {data} -v lists the sweeps' runs)")


def export(
    data: Path = typer.Option(..., "--data", "-d", metavar="DIR", help="data directory of `musclepipe sweep`"),
    run: str = typer.Option(..., "--run", "-r", metavar="RUN_ID", help="the run's id (or a unique prefix of it)"),
    out: Path = typer.Option(..., "--out", "-o", help="file to write: .mat (MATLAB; metadata as a struct), .csv or .parquet"),
) -> None:
    """Write one run of a sweep to a MATLAB .mat, CSV or Parquet file, with its metadata."""
    from musclepipe.cli.progress import busy
    from musclepipe.cli.run_output import RunOutputs
    from musclepipe.pipeline.store import load_run

    try:
        outputs = RunOutputs(out, None)  # the path checked before any work
        run_id = find_run(data, run)
        with busy(f"export: run {run_id} to {out}"):
            df = load_run(data, run_id)
            outputs.write(df, {"command": " ".join(["musclepipe", *sys.argv[1:]])})
    except OSError as exc:  # a damaged run file (load_run) or an unreadable folder
        from musclepipe.cli.sweep_commands import os_error_line

        typer.echo(f"error: {os_error_line(exc, 'export')}", err=True)
        raise typer.Exit(1)
    except MusclepipeError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2)
    typer.echo(f"wrote {out} (run {run_id}, {len(df)} samples, {len(df.columns)} columns)")


def register(app: typer.Typer) -> None:
    app.command("export")(export)
