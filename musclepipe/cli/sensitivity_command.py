"""``musclepipe sensitivity CONFIG --data DIR --out OUT``: a thin layer over
:func:`musclepipe.studies.sensitivity.run_study` (docs/sensitivity.md).

Exit codes: 0 indices written (points left out of them, if any, are reported on stderr and in
OUT/excluded.csv); 1 runs lost or missing (the next call computes them), or a file could not be
written; 2 bad config or option (one line ``error: ...``, nothing written); 130 interrupted.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer


def _fail(message: str, code: int = 2):
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def sensitivity(
    config: str = typer.Argument(..., metavar="CONFIG", help="study config (TOML [sensitivity]), e.g. configs/sensitivity-thesis.toml"),
    data: str = typer.Option(..., "--data", "-d", metavar="DIR", help="data directory of the runs (DIR/summary; cached, resumable)"),
    out: str = typer.Option(..., "--out", "-o", metavar="OUT", help="folder for indices.csv, s2.csv, points.csv, excluded.csv, the figures"),
    jobs: Optional[str] = typer.Option(None, "--jobs", "-j", metavar="N", help="local worker processes (default: all cores)"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="tcp://HOST:PORT", help="run on an existing Dask cluster"),
    dask_local: Optional[str] = typer.Option(None, "--dask-local", metavar="N", help="start a loopback Dask LocalCluster with N workers"),
    max_runs: Optional[str] = typer.Option(None, "--max-runs", metavar="N", help="refuse a study of more runs than this (default 500,000)"),
    max_memory: Optional[str] = typer.Option(None, "--max-memory", metavar="GB", help="refuse a study estimated to hold more memory (default: half this machine's)"),
) -> None:
    """Sobol (Saltelli, with S2) or Morris sensitivity of summary outputs to model parameters."""
    from musclepipe.cli.progress import SweepProgress
    from musclepipe.cli.sweep_commands import _count, heal, os_error_line
    from musclepipe.errors import InputError
    from musclepipe.studies.sensitivity import load_study, run_study
    from musclepipe.studies.sensitivity.limits import check_size

    n_jobs, n_dask, n_max = _count("--jobs", jobs), _count("--dask-local", dask_local), _count("--max-runs", max_runs)
    memory = None
    if max_memory is not None:
        try:
            memory = float(max_memory) * 1e9
        except ValueError:
            _fail(f"--max-memory {max_memory!r} is not a number of GB")
        if not 0 < memory < float("inf"):
            _fail(f"--max-memory {max_memory!r} must be a positive number of GB")
    if scheduler is not None and n_dask is not None:
        _fail("--scheduler and --dask-local exclude each other")
    if scheduler is not None and "://" not in scheduler:
        _fail(f"--scheduler {scheduler!r} is not an address like tcp://127.0.0.1:8786")
    if Path(data).exists() and not Path(data).is_dir():
        _fail(f"--data {data!r} is not a directory")
    if Path(out).exists() and not Path(out).is_dir():
        _fail(f"--out {out!r} is not a directory")
    try:
        cfg = load_study(config)
    except InputError as exc:
        _fail(str(exc))
    try:
        check_size(cfg, n_max, memory)  # before heal() creates anything
        heal(data)
        r = run_study(cfg, out, data=data, jobs=n_jobs, scheduler=scheduler, dask_local=n_dask,
                      progress=SweepProgress(f"sensitivity-{cfg.name}"), max_runs=n_max, max_memory=memory,
                      notify=lambda line: typer.echo(line, err=True))
    except InputError as exc:
        _fail(str(exc))
    except OSError as exc:
        _fail(os_error_line(exc, "sensitivity"), 1)
    except KeyboardInterrupt:
        typer.echo("interrupted: run the same command again to resume (finished runs are kept)", err=True)
        raise typer.Exit(130)
    s = r.sweep
    typer.echo(f"sensitivity {cfg.name}: {cfg.method}, {len(cfg.names)} parameters, N={cfg.samples}: {r.runs} runs "
               f"({s['computed']} computed, {s['cached']} already complete, {s['failed']} failed; "
               f"{s['executor'] or 'nothing to run'}; {r.wall_s:.2f} s) -> {Path(out) / 'indices.csv'}, "
               + ", ".join(str(Path(out) / f) for f in r.files if f.endswith(".png")))
    if len(r.excluded):
        for (o, reason), g in r.excluded.groupby(["output", "reason"], sort=False):
            typer.echo(f"left out of the indices of {o}: {len(g)} points ({g['block'].nunique()} blocks): {reason}", err=True)
        typer.echo(f"the points left out are listed in {Path(out) / 'excluded.csv'}", err=True)
    if s["missing"] or s["errors"]:
        typer.echo(f"{s['missing']} runs missing, {s['errors']} chunks lost: run the same command again", err=True)
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    app.command("sensitivity")(sensitivity)
