"""The readers of a dataset (``analyze``, ``tables``, ``compare``) refuse a partial one.

A summary file with a damaged page is moved to ``DIR/quarantine`` by the quick check every
command runs (:func:`musclepipe.pipeline.repair.heal`); its runs then count as missing and the
next ``sweep`` recomputes them.  Until it has, a reader would use fewer runs than the sweeps
hold without a word (points from 21 of 24 runs), so these commands stop with one line naming
the file and what to do (exit 1): a sweep of its config, or removing the quarantined file to go
on without its runs.  A damaged file that could not be moved (a read-only disk) is not read
either (:func:`musclepipe.pipeline.integrity.whole_files`) and stops them the same way.
"""

from __future__ import annotations

from pathlib import Path

import typer


def heal_or_refuse(data, command: str) -> None:
    """Heal DIR (one line per damaged file, on stderr); exit 1 with one line when its summaries
    are partial (a damaged summary file whose runs are not recomputed yet).  A summary file found
    damaged now is said in that line, not in one of its own."""
    from musclepipe.pipeline.repair import heal, unrecovered

    data = Path(data)
    if not data.is_dir():
        return
    problems = heal(data)
    summary = [p for p in problems if p.path.parent.name == "summary"]
    for p in problems:
        if p not in summary:
            typer.echo(p.line(data), err=True)
    stuck = [p for p in summary if p.moved_to is None]
    if stuck:
        _refuse(command, f"{stuck[0].line(data)}; its runs are missing: move it out of "
                         f"{str(data / 'summary')!r} and run `musclepipe sweep` of its config")
    lost = unrecovered(data)
    if lost:
        n = sum(len(ids) for _, ids in lost)
        first = lost[0][0]
        more = f" (and {len(lost) - 1} more)" if len(lost) > 1 else ""
        found = f"{summary[0].line(data).split('; the next')[0]}: " if summary else ""
        _refuse(command, f"{found}{n} runs of the damaged summary file {str(first)!r}{more} are missing; "
                         "run `musclepipe sweep` of their config to recompute them, or remove "
                         f"{str(first)!r} to go on without them")


def _refuse(command: str, why: str) -> None:
    typer.echo(f"error: {command}: refusing a partial dataset: {why}", err=True)
    raise typer.Exit(1)
