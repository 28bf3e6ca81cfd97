"""``musclepipe configs``, ``musclepipe quick-release`` and ``musclepipe reproduce`` (registered on
the main app by :mod:`musclepipe.cli.main`): what a pip user needs to reach the thesis without a
checkout (the shipped configs, :mod:`musclepipe.pipeline.shipped`) and the whole pipeline of
``make reproduce`` (:data:`musclepipe.analysis.stages.STAGES`) as one installed command.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import List, Optional

import typer

from musclepipe.cli.options import fail as _fail


def config_option(default: str):
    """``--config`` of an analysis command: the sweep config(s) its runs were swept with."""
    return typer.Option([], "--config", "-c", metavar="CONFIG",
                        help=f"sweep config the runs in DIR were swept with: a file or a shipped name "
                             f"(`musclepipe configs`), repeatable [default: {default}]")


def source(data: Path, configs: List[str]):
    """The runs the analysis reads: the data directory (the stage's default configs) or, with
    ``--config``, a RunSource over the configs given (each checked here, one line if unreadable)."""
    if not configs:
        return data
    from musclepipe.analysis.runs import RunSource
    from musclepipe.errors import InputError
    from musclepipe.pipeline.shipped import resolve

    for c in configs:
        resolve(c)  # a shipped name given here is said on stderr, as for `sweep`
    src = RunSource(data, configs)
    try:
        src.index  # reads and expands every config now: a bad one is one line before any work
    except InputError as exc:
        _fail(str(exc))
    return src


def step(command: str, label: str, work):
    """``work()`` under a spinner (``label``, on a terminal); a full or read-only disk is one line
    and exit 1, bad input one line and exit 2."""
    from musclepipe.cli.progress import busy
    from musclepipe.cli.sweep_commands import os_error_line
    from musclepipe.errors import MusclepipeError

    try:
        with busy(label):
            return work()
    except OSError as exc:
        _fail(os_error_line(exc, command), 1)
    except MusclepipeError as exc:
        _fail(str(exc))


configs_app = typer.Typer(help="List the configs shipped with musclepipe, or copy one out to edit.",
                          invoke_without_command=True, no_args_is_help=False)


@configs_app.callback()
def configs_list(ctx: typer.Context) -> None:
    """List the shipped configs (a name works wherever a config file does), or copy one out to edit."""
    if ctx.invoked_subcommand is not None:
        return
    from musclepipe.pipeline.shipped import shipped_dir, shipped_names

    for name in shipped_names():
        comment = [line.lstrip("#").strip() for line in (shipped_dir() / f"{name}.toml").read_text().splitlines()
                   if line.startswith("#")]
        first = " ".join(comment)
        first = first if len(first) <= 76 else first[:75].rsplit(" ", 1)[0] + " ..."
        typer.echo(f"{name:20s} {first}")
    typer.echo(f"(in {shipped_dir().resolve()}; `musclepipe configs copy NAME [DIR]` writes one to edit)", err=True)


@configs_app.command("copy")
def configs_copy(name: str = typer.Argument(..., metavar="NAME", help="a shipped config (`musclepipe configs`)",
                                            autocompletion=lambda: _shipped()),
                 folder: Path = typer.Argument(Path("."), metavar="[DIR]", help="folder to write NAME.toml into")) -> None:
    """Write the shipped config NAME to DIR/NAME.toml (never over an existing file)."""
    from musclepipe.errors import InputError
    from musclepipe.pipeline.shipped import copy_out

    try:
        dest = copy_out(name, folder)
    except InputError as exc:
        _fail(str(exc))
    except OSError as exc:
        from musclepipe.cli.sweep_commands import os_error_line

        _fail(os_error_line(exc, "configs copy"), 1)
    typer.echo(f"wrote {dest}")


def _shipped() -> list[str]:
    from musclepipe.pipeline.shipped import shipped_names

    return shipped_names()


def quick_release(
    out: Path = typer.Option(Path("reports"), "--out", "-o", help="folder for the CSVs and the notes"),
    data: Path = typer.Option(Path("data"), "--data", "-d", help="data directory swept with the quick-release config"),
    configs: List[str] = config_option("quick-release"),
) -> None:
    """The quick-release analysis (thesis §5.9): the thesis methods' table, the diagnosis, the round trip and the notes."""
    from musclepipe.analysis.quickrelease.outputs import write_report

    src = source(data, configs)
    paths = step("quick-release", "quick-release: reading the runs", lambda: write_report(out, src))
    typer.echo("\n".join(str(p) for p in paths.values()))


def reproduce(
    out: Path = typer.Option(Path("reports"), "--out", "-o", help="folder for the report and every file it reads"),
    data: Path = typer.Option(Path("data"), "--data", "-d", help="data directory for the sweeps (reused: a sweep does only what is missing)"),
    jobs: int = typer.Option(2, "--jobs", "-j", min=1, help="stages run side by side (each sweep uses every core)"),
    dry_run: bool = typer.Option(False, "--dry-run", help="print the commands, run nothing"),
) -> None:
    """Run the whole pipeline of `make reproduce`: compile, the three sweeps, claims, compare,
    quick release, figures, sensitivity, identify-design, then the report (OUT/REPORT.html).

    Stages that do not need each other's files run JOBS at a time; each one's output is printed
    when it ends.  A stage that fails stops the rest (exit 1, the stage named)."""
    from musclepipe.analysis.stages import STAGES

    commands = {s.name: s.argv(str(data), str(out)) for s in STAGES}
    if dry_run:
        for s in STAGES:
            typer.echo("musclepipe " + " ".join(commands[s.name]))
        return
    code = _run_stages(STAGES, commands, jobs)
    if code:
        raise typer.Exit(code)
    typer.echo(f"reproduced: {out / 'REPORT.html'}")


def _run_stages(stages, commands: dict, jobs: int) -> int:
    """Start each stage once the stages it needs are done, at most ``jobs`` at once; 0, or the
    exit status after the first failure (running stages finish, no new one starts)."""
    import subprocess
    import tempfile
    import time

    waiting = list(stages)
    done: set[str] = set()
    running: dict = {}
    failed = None
    try:
        while waiting or running:
            while failed is None and len(running) < jobs:
                ready = next((s for s in waiting if all(a in done for a in s.after)), None)
                if ready is None:
                    break
                waiting.remove(ready)
                log = tempfile.TemporaryFile()
                argv = [sys.executable, "-m", "musclepipe.cli.main", *commands[ready.name]]
                running[ready.name] = (subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT), log,
                                       time.perf_counter())
            if not running:
                break
            time.sleep(0.2)
            for name, (proc, log, t0) in list(running.items()):
                if proc.poll() is None:
                    continue
                del running[name]
                log.seek(0)
                text = log.read().decode(errors="replace")
                log.close()
                typer.echo(f"== {name}: musclepipe {' '.join(commands[name])} "
                           f"({time.perf_counter() - t0:.0f} s, exit {proc.returncode})")
                if text:
                    typer.echo(text.rstrip("\n"))
                if proc.returncode == 0:
                    done.add(name)
                elif failed is None:
                    failed = (name, proc.returncode)
    except KeyboardInterrupt:
        for proc, _, _ in running.values():
            proc.terminate()
        for proc, _, _ in running.values():
            proc.wait()
        typer.echo("error: reproduce: interrupted; the files of the finished stages are kept", err=True)
        return 130
    if failed is not None:
        left = [s.name for s in waiting]
        typer.echo(f"error: reproduce: stage {failed[0]} failed (exit {failed[1]}): "
                   f"musclepipe {' '.join(commands[failed[0]])}"
                   + (f"; not run: {', '.join(left)}" if left else ""), err=True)
        return 1
    return 0


def register(app: typer.Typer) -> None:
    app.add_typer(configs_app, name="configs")
    app.command("quick-release")(quick_release)
    app.command("reproduce")(reproduce)
