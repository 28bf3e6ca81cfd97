"""A rich progress bar on stderr (done/total, failed, rate, ETA), silent when stderr is not a TTY.

rich.progress is imported when a bar starts, not when this module is imported (fast CLI start).
"""

from __future__ import annotations

import functools
import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress


def _surely_not_a_terminal() -> bool:
    """True when ``rich.console.Console(stderr=True).is_terminal`` is sure to be False: stderr is
    not a TTY and neither TTY_COMPATIBLE nor FORCE_COLOR, which rich reads, says otherwise.  A
    sweep's or analyze's output piped to a file then does not import rich at all (a part of
    their start-up, docs/performance.md)."""
    tty_compatible = os.environ.get("TTY_COMPATIBLE", "")
    if tty_compatible == "0":
        return True
    if tty_compatible == "1" or os.environ.get("FORCE_COLOR") is not None:
        return False
    isatty = getattr(sys.stderr, "isatty", None)
    try:
        return isatty is None or not isatty()
    except ValueError:  # a closed stderr
        return True


@functools.cache
def _rate_column() -> type:
    """A column showing finished runs per second (a ProgressColumn subclass, made on first use)."""
    from rich.progress import ProgressColumn
    from rich.text import Text

    class _Rate(ProgressColumn):
        def render(self, task) -> Text:
            speed = task.finished_speed or task.speed
            return Text("-- runs/s" if speed is None else f"{speed:,.1f} runs/s", style="cyan")

    return _Rate


class SweepProgress:
    """``start(total, done)``, ``advance(ok, failed)``, ``note(text)``, ``stop()``."""

    def __init__(self, name: str, enabled: bool | None = None, console: Console | None = None):
        if console is None and enabled is None and _surely_not_a_terminal():
            enabled = False  # no console is ever asked for
        elif console is None:
            from rich.console import Console

            console = Console(stderr=True)
        self.console = console
        self.enabled = self.console.is_terminal if enabled is None else enabled
        self.name = name
        self.failed = 0
        self._p: Progress | None = None
        self._task = None

    def note(self, text: str) -> None:
        if not self.enabled:
            return
        if self._p is None:
            self.console.print(f"[dim]{self.name}: {text}[/dim]")
        else:
            self._p.update(self._task, description=f"{self.name} ({text})")

    def start(self, total: int, done: int) -> None:
        if not self.enabled:
            return
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self._p = Progress(
            TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("[red]failed {task.fields[failed]}"), _rate_column()(), TextColumn("ETA"),
            TimeRemainingColumn(), console=self.console, transient=False,
        )
        self._p.start()
        self._task = self._p.add_task(self.name, total=total, completed=done, failed=0)

    def advance(self, ok: int, failed: int) -> None:
        self.failed += failed
        if self._p is not None:
            self._p.update(self._task, advance=ok + failed, failed=self.failed)

    def stop(self) -> None:
        if self._p is not None:
            self._p.stop()
            self._p = None


class Steps:
    """A bar over ``total`` named steps (``figures``: one per figure) on stderr, silent when
    stderr is not a terminal: ``with Steps("figures", n) as s: ... s.advance(name)``."""

    def __init__(self, name: str, total: int, console: Console | None = None) -> None:
        if console is None:
            from rich.console import Console

            console = Console(stderr=True)
        self.console, self.name, self.total = console, name, total
        self._p: Progress | None = None

    def __enter__(self) -> "Steps":
        if self.console.is_terminal:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self._p = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                               TimeElapsedColumn(), console=self.console, transient=True)
            self._p.start()
            self._task = self._p.add_task(self.name, total=self.total)
        return self

    def advance(self, what: str = "") -> None:
        if self._p is not None:
            self._p.update(self._task, advance=1, description=f"{self.name} {what}".strip())

    def __exit__(self, *exc) -> None:
        if self._p is not None:
            self._p.stop()


def busy(text: str, console: Console | None = None):
    """A spinner with ``text`` on stderr while a step of unknown length runs (a terminal only)."""
    import contextlib

    if console is None and _surely_not_a_terminal():
        return contextlib.nullcontext()
    if console is None:
        from rich.console import Console

        console = Console(stderr=True)
    return console.status(text) if console.is_terminal else contextlib.nullcontext()
