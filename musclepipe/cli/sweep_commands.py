"""``musclepipe sweep``, ``status`` and ``verify`` (registered on the main typer app by cli.py).

Exit codes: 0 every run complete; 1 some run failed or is missing (the summary says which);
2 bad config, override or option (one line ``error: ...``, nothing written); 130 interrupted.
``verify``: 0 every file sound, 1 damaged files found (moved to DIR/quarantine), 2 bad option.
``sweep``, ``status`` and ``analyze`` first move damaged files (the cheap check of
:mod:`musclepipe.pipeline.integrity`) to DIR/quarantine, one line each on stderr.
"""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from musclepipe.cli.options import end_at_once, exit_interrupted
from musclepipe.cli.tabular import Format, emit_table, format_option

_SWEEP_HELP = """Run a sweep config into a Parquet dataset: DIR/summary (a row per run), DIR/runs (traces; cached, resumable).

OVERRIDEs use Hydra's grammar: models=1,4  frequencies='range(20,101,20)'  se_stiffness=1500,3000
loads='{start:0,stop:5,step:0.5}'  ~duration (back to the thesis default).  A range's stop is
excluded, in an override as in a config's {start, stop, step} table.  A re-run does only
what is missing; --force recomputes everything."""


def _fail(message: str, code: int = 2):
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def heal(data, full: bool = False) -> list:
    """Move the damaged files of DIR to DIR/quarantine; one line each on stderr."""
    from musclepipe.pipeline.repair import heal as _heal

    data = Path(data)
    if not data.is_dir():
        return []
    problems = _heal(data, full=full)
    for p in problems:
        typer.echo(p.line(data), err=True)
    return problems


def _check_data(data):
    """``--data`` as a Path; one line and exit 2 when Arrow cannot take its name (not UTF-8)."""
    from musclepipe.errors import InputError
    from musclepipe.pipeline.store import check_data_dir

    if data is None:
        return None
    try:
        return check_data_dir(data)
    except InputError as exc:
        _fail(str(exc))


def os_error_line(exc: OSError, command: str) -> str:
    """One line for an OSError met by a command: the path and what was being done (a
    :class:`~musclepipe.pipeline.io.WriteFailed` says both itself)."""
    from musclepipe.pipeline.integrity import DamagedFile
    from musclepipe.pipeline.io import WriteFailed

    if isinstance(exc, (WriteFailed, DamagedFile)):
        return f"{command}: {exc}"
    where = f" {str(exc.filename)!r}" if exc.filename else ""
    return f"{command}: cannot access{where}: {exc.strerror or exc}"


def _count(label: str, raw: Optional[str], minimum: int = 1) -> Optional[int]:
    if raw is None:
        return None
    try:
        v = int(raw)
    except ValueError:
        _fail(f"{label} {raw!r} is not a whole number")
    if v < minimum:
        _fail(f"{label} {raw!r} must be >= {minimum}")
    return v


def sweep(
    config: str = typer.Argument(..., metavar="CONFIG", help="sweep config (TOML), e.g. configs/thesis.toml"),
    overrides: Optional[List[str]] = typer.Argument(None, metavar="OVERRIDE", help="KEY=VALUE in Hydra's grammar (see above)"),
    data: Optional[str] = typer.Option(None, "--data", "-d", metavar="DIR", help="data directory (results under DIR/runs) [required unless --dry-run]"),
    jobs: Optional[str] = typer.Option(None, "--jobs", "-j", metavar="N", help="local worker processes (default: all cores)"),
    dry_run: bool = typer.Option(False, "--dry-run", help="list the expanded runs (and, with --data, which are done); write nothing"),
    force: bool = typer.Option(False, "--force", help="recompute runs that are already complete"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="tcp://HOST:PORT", help="run on an existing Dask cluster"),
    dask_local: Optional[str] = typer.Option(None, "--dask-local", metavar="N", help="start a loopback Dask LocalCluster with N workers"),
    chunk_size: Optional[str] = typer.Option(None, "--chunk-size", metavar="N", help="runs per simulate_batch call (default: automatic)"),
    rrd: Optional[Path] = typer.Option(None, "--rrd", metavar="FILE", help="also write the sweep's complete runs to a rerun recording (every 10th sample)"),
    strict: bool = typer.Option(False, "--strict", help="a parameter value outside its plausible range is an error, not a warning"),
    max_runs: Optional[str] = typer.Option(None, "--max-runs", metavar="N", help="refuse a sweep of more runs than N (default 1,000,000; docs/limits.md)"),
    fmt: Format = format_option(),
) -> None:
    from musclepipe.pipeline.interrupts import StopRequest

    # Ctrl-C and SIGTERM, any number, from here to the exit: noted, not raised (.interrupts)
    stop = StopRequest()
    with stop.installed(ignore_after_stop=True):
        _sweep(stop, config, overrides, data, jobs, dry_run, force, scheduler, dask_local, chunk_size, rrd, max_runs,
               strict, fmt)


def _sweep(stop, config, overrides, data, jobs, dry_run, force, scheduler, dask_local, chunk_size, rrd,
           max_runs, strict, fmt=Format.auto) -> None:
    from musclepipe.errors import InputError
    from musclepipe.pipeline import load_config
    from musclepipe.pipeline.expand import MAX_RUNS
    from musclepipe.pipeline.plan import Plan

    if strict:
        from musclepipe.cli.options import strict_warnings

        strict_warnings()
    limit = _count("--max-runs", max_runs) or MAX_RUNS
    try:
        with stop.raising():  # reading and expanding write nothing: a signal may stop them anywhere
            cfg = load_config(config, overrides or [])
            runs = Plan.of_config(cfg, max_runs=limit)  # counted, not made: made a block at a time
    except InputError as exc:
        _fail(str(exc))
    except KeyboardInterrupt:
        _fail("interrupted: stopped before any run started, nothing was written", 130)
    n_jobs = _count("--jobs", jobs)
    n_dask = _count("--dask-local", dask_local)
    n_chunk = _count("--chunk-size", chunk_size)
    if scheduler is not None and n_dask is not None:
        _fail("--scheduler and --dask-local exclude each other")
    if jobs is not None and (scheduler is not None or n_dask is not None):
        _fail("--jobs is for the local process pool; a Dask cluster has its own workers")
    if scheduler is not None and "://" not in scheduler:
        _fail(f"--scheduler {scheduler!r} is not an address like tcp://127.0.0.1:8786")
    if data is None and not dry_run:
        _fail("--data DIR is required (where the runs go)")
    if data is not None and Path(data).exists() and not Path(data).is_dir():
        _fail(f"--data {data!r} is not a directory")
    _check_data(data)
    if dry_run:
        try:
            with stop.raising():
                _dry_run(cfg, runs, data, fmt)
        except KeyboardInterrupt:
            _fail("interrupted", 130)
        return
    if rrd is not None and rrd.suffix != ".rrd":
        _fail(f"--rrd {str(rrd)!r} must end in .rrd")
    _run(cfg, runs, data, n_jobs, force, scheduler, n_dask, n_chunk, rrd, stop)


def _record(runs, data, rrd: Path) -> None:
    """The runs of this sweep that are complete, as one recording (1 ms resolution keeps the
    thesis sweep's 184 runs at 83 MB)."""
    from musclepipe.analysis.recording import write_recording
    from musclepipe.pipeline.store import complete_ids, load_run

    done = complete_ids(Path(data))
    ids = [r.run_id for block in runs.blocks() for r in block if r.run_id in done]
    if ids:
        write_recording((load_run(Path(data), i) for i in ids), rrd, every=10, recording_name=f"sweep {len(ids)} runs")
        typer.echo(f"wrote {rrd} ({len(ids)} runs)")


#: runs a dry run lists (the counts are of all of them)
DRY_RUN_HEAD = 20


def _dry_run(cfg, plan, data, fmt) -> None:
    """The first DRY_RUN_HEAD runs and the counts of all, a block at a time (a 10^7-run sweep
    is never held)."""
    import numpy as np

    from musclepipe.pipeline.execute import survey
    from musclepipe.pipeline.plan import ids_u64, isin_sorted
    from musclepipe.pipeline.store import failed_ids

    head = []
    for block in plan.blocks():
        head += block[:DRY_RUN_HEAD - len(head)]
        if len(head) >= DRY_RUN_HEAD:
            break
    state = {}
    title = f"sweep {cfg.name}: {plan.total} runs from {len(cfg.grids)} grid(s)"
    if data:
        sv = survey(plan, Path(data))
        failed = np.unique(ids_u64(list(failed_ids(Path(data)))))
        is_failed = sv.todo & isin_sorted(failed, sv.ids)
        n_failed = int(is_failed.sum())
        title += f"; in {data}: {plan.total - sv.n_todo} complete, {n_failed} failed, {sv.n_todo - n_failed} to run"
        for r, todo, bad in zip(head, sv.todo, is_failed):
            state[r.run_id] = "failed" if bad else "todo" if todo else "complete"
    columns = ["run_id", "state", "run", "labels"] if data else ["run_id", "run", "labels"]
    rows = [[r.run_id, *([state[r.run_id]] if data else []), r.describe(), "; ".join(r.labels)] for r in head]
    if plan.total > len(head):
        title += f" (the first {len(head)} listed)"
    emit_table(title, columns, rows, fmt)


def _run(cfg, runs, data, jobs, force, scheduler, dask_local, chunk_size, rrd=None, stop=None) -> None:
    from musclepipe.cli.progress import SweepProgress
    from musclepipe.errors import InputError
    from musclepipe.pipeline import run_sweep

    progress = SweepProgress(cfg.name)
    try:
        heal(data)  # a damaged run file is missing: this sweep recomputes it
    except OSError as exc:
        _fail(os_error_line(exc, "sweep"), 1)
    try:
        s = run_sweep(cfg, runs, data, jobs=jobs, force=force, scheduler=scheduler, dask_local=dask_local,
                      chunk_size=chunk_size, progress=progress, heal=False, stop=stop)  # healed above, with its lines
    except InputError as exc:
        _fail(str(exc))
    if rrd is None:  # workers joined, files closed: nothing is left to the interpreter's exit
        end_at_once()
    if not s.counted:  # a signal while the runs were being surveyed (or the lock awaited)
        _fail(f"interrupted: stopped before any run started ({s.total} runs planned); "
              f"run the same command again to resume", 130)
    rate = f", {s.computed / s.wall_s:.1f} runs/s" if s.computed and s.wall_s > 0 else ""
    mb = f", {s.bytes / 1e6:.1f} MB written" if s.bytes else ""
    typer.echo(f"sweep {s.name}: {s.total} runs: {s.computed} computed, {s.cached} already complete, "
               f"{len(s.failed)} failed, {s.missing} missing ({s.wall_s:.2f} s{rate}{mb}; "
               f"{s.executor or 'nothing to run'}) -> {Path(data) / ('runs' if cfg.output.traces else 'summary')}")
    for run, err in s.failed[:10]:
        typer.echo(f"failed {run.run_id} ({run.describe()}): {err}", err=True)
    if len(s.failed) > 10:
        typer.echo(f"... and {len(s.failed) - 10} more failed runs (musclepipe status --data {data} -v)", err=True)
    for run, err in s.errors[:10]:
        typer.echo(f"error {'' if run is None else run.run_id + ' '}{err}", err=True)
    if s.failed:
        typer.echo(f"failures are recorded in {Path(data) / 'failed'}; they are retried on the next run", err=True)
    if s.interrupted:
        typer.echo(f"interrupted: {s.missing} runs missing; run the same command again to resume", err=True)
        exit_interrupted()
    if s.lost:
        typer.echo(f"error: {s.lost}: {s.missing} runs not done (those written are kept); "
                   f"run the same command again, with a scheduler, to resume", err=True)
        raise typer.Exit(1)
    if rrd is not None:
        try:
            _record(runs, data, rrd)
        except InputError as exc:
            _fail(str(exc))
        except OSError as exc:
            _fail(os_error_line(exc, "sweep --rrd"), 1)
    if not s.ok:
        raise typer.Exit(1)


def status(
    data: str = typer.Option(..., "--data", "-d", metavar="DIR", help="data directory of the sweeps"),
    verbose: bool = typer.Option(False, "--verbose", "-v", help="also list the failed and missing runs"),
    fmt: Format = format_option(),
) -> None:
    """Per sweep in DIR: runs complete (summarised), traced, failed, missing."""
    from musclepipe.pipeline.store import (
        complete_ids,
        failed_ids,
        read_failure,
        read_manifests,
        stale_temp_files,
    )
    from musclepipe.pipeline.summaries import (
        damaged_summary_files,
        summarised_ids,
        summary_files,
        traced_by_sweep,
    )

    root = _check_data(data)
    if not root.is_dir():
        _fail(f"--data {data!r} is not a directory")
    damaged = heal(root)
    traced, failed = complete_ids(root), failed_ids(root)
    # complete: summarised, and traced where the sweep that summarised it keeps traces
    done = summarised_ids(root) - (traced_by_sweep(root) - set(traced))
    manifests = read_manifests(root)
    if not manifests and any(p.path.parent.name == "sweeps" for p in damaged):
        typer.echo(f"no readable sweep manifest in {data}: the next `musclepipe sweep` of each config writes it again")
    elif not manifests:
        typer.echo(f"no sweeps in {data} (no {root / 'sweeps'}/*.json)")
    import numpy as np

    from musclepipe.pipeline.plan import ids_u64, isin_sorted
    from musclepipe.pipeline.record import manifest_ids, manifest_runs

    # counted as sorted uint64 ids (8 bytes a run), not sets of strings: a manifest may list 10^7
    done_u = np.unique(ids_u64(list(done)))
    traced_u, failed_u = np.unique(ids_u64(list(traced))), np.unique(ids_u64(list(failed)))
    rows = []
    for m in manifests:
        try:
            ids = manifest_ids(root, m)
        except (OSError, ValueError) as exc:  # a record file gone or damaged: the next sweep writes it again
            typer.echo(f"sweep {m.get('name', '?')}: cannot read its record {m.get('record')}: {exc}", err=True)
            continue
        is_done, is_failed = isin_sorted(done_u, ids), isin_sorted(failed_u, ids)
        c, t = int(is_done.sum()), int(isin_sorted(traced_u, ids).sum())
        f = int((~is_done & is_failed).sum())
        rows.append((m.get("name", "?"), m.get("digest", ""), len(ids), c, f, len(ids) - c - f, t,
                     " ".join(m.get("overrides") or []) or "-", (m, ~is_done)))
    if rows:
        emit_table(f"sweeps in {data}", ["sweep", "id", "runs", "complete", "failed", "missing", "traced", "overrides"],
                   [r[:-1] for r in rows], fmt)
    if rows and verbose:
        lost = [(m.get("name", "?"), r) for *_, (m, mask) in rows for r in manifest_runs(root, m, mask)]
        if lost:
            emit_table(f"runs not complete in {data}", ["sweep", "run_id", "state", "run", "error"],
                       [[name, r["run_id"], "failed" if r["run_id"] in failed else "missing", r.get("describe", ""),
                         read_failure(failed[r["run_id"]]).get("error") if r["run_id"] in failed else ""]
                        for name, r in lost], fmt)
    sfiles = summary_files(root)
    ssize = sum(p.stat().st_size for p in sfiles if p.exists())
    size = sum(p.stat().st_size for p in traced.values() if p.exists())
    stale = len(stale_temp_files(root))
    said = {p.path for p in damaged}  # heal's lines named these already
    for p in (damaged_summary_files(root) if sfiles else []):
        if p in said:
            continue
        typer.echo(f"unreadable summary file {p} (its runs count as missing; the next sweep computes them)", err=True)
    typer.echo(f"{data}: {len(done)} complete runs ({len(sfiles)} summary files, {ssize / 1e6:.1f} MB), "
               f"{len(traced)} run files ({size / 1e6:.1f} MB), {len(failed)} failure records"
               + (f", {stale} temporary files of killed writers (invisible to readers; the next sweep removes them)"
                  if stale else ""))


def verify(
    data: str = typer.Option(..., "--data", "-d", metavar="DIR", help="data directory of the sweeps"),
    repair: bool = typer.Option(False, "--repair", help="also remove summary rows that repeat a run (one row per run stays)"),
) -> None:
    """Check every file in DIR whole (size and SHA-256 recorded when written, every Parquet page's
    checksum); move damaged ones to DIR/quarantine (the next sweep recomputes them); report
    summary rows that repeat a run (--repair removes them); exit 1 if anything is wrong."""
    from musclepipe.pipeline.integrity import dataset_files, read_record

    root = Path(data)
    if not root.is_dir():
        _fail(f"--data {data!r} is not a directory")
    from musclepipe.pipeline import locks

    # no sweep writes while the files are checked and repaired (a sweep waits, then resumes)
    try:
        lock = locks.acquire(root, notify=lambda line: typer.echo(line, err=True), what="verify")
    except KeyboardInterrupt:
        _fail("interrupted while waiting for the sweep that holds the data directory; nothing was changed", 130)
    try:
        _verify(root, data, repair, dataset_files, read_record)
    finally:
        if lock is not None:
            lock.release()


def _verify(root: Path, data: str, repair: bool, dataset_files, read_record) -> None:
    import time

    from musclepipe.pipeline.duplicates import find_duplicates, remove_duplicates

    t0 = time.perf_counter()
    files = list(dataset_files(root))
    unrecorded = sum(1 for f in files if f.suffix == ".parquet" and read_record(f) is None)
    nbytes = sum(f.stat().st_size for f in files if f.exists())
    try:
        bad = heal(root, full=True)
    except OSError as exc:
        _fail(os_error_line(exc, "verify"), 1)
    moved = sum(p.moved_to is not None for p in bad)  # not moved: a read-only directory (said per file)
    typer.echo(f"{data}: {len(files)} files ({nbytes / 1e6:.1f} MB) checked in {time.perf_counter() - t0:.2f} s: "
               f"{len(files) - len(bad)} sound, {len(bad)} damaged"
               + (f" ({moved} moved to {root / 'quarantine'}; `musclepipe sweep` recomputes them)" if moved else "")
               + (f" ({len(bad) - moved} left in place: they could not be moved)" if len(bad) > moved else "")
               + (f"; {unrecorded} without a recorded checksum (checked by footer and page checksums)"
                  if unrecorded else ""))
    try:
        dups = remove_duplicates(root) if repair else find_duplicates(root)
    except OSError as exc:
        _fail(os_error_line(exc, "verify --repair" if repair else "verify"), 1)
    if dups.rows and repair:
        typer.echo(f"{data}: removed {dups.line()}; one row per run is left")
    elif dups.rows:
        typer.echo(f"{data}: {dups.line()}: readers count those runs more than once; "
                   f"`musclepipe verify --repair` removes them", err=True)
    if bad or (dups.rows and not repair):
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    app.command("sweep", help=_SWEEP_HELP)(sweep)
    app.command("status")(status)
    app.command("verify")(verify)
