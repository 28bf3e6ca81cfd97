"""Typed options shared by the commands, and how problems with them are shown (docs/cli.md).

``-m`` is a model 1-9, ``-f`` one of the frequencies the fv/fl tables have (the thesis's five
unless ``--relations`` gives others), ``-l`` a load in N: typed (typer ``parser`` functions), so
``--help`` shows ``[1-9]``, ``[20|40|60|80|100]``, ``FLOAT`` and a wrong value is refused before
any work, in one line that says why.  Short flags have one meaning in every command: ``-d`` is ``--data``,
``-o`` ``--out``, ``-j`` ``--jobs``, ``-s`` ``--set``; ``run``'s duration is ``--duration`` / ``-T``.

A usage error (a missing or unknown option, a value of the wrong type) is one line ``error: ...``
on stderr with exit 2, like every other bad input, instead of click's boxed usage text
(:func:`run_app`); an :class:`~musclepipe.model.units.ImplausibleValue` warning is one line
``warning: ...`` (:func:`one_line_warnings`).
"""

from __future__ import annotations

import os
import sys
import warnings

from typer.core import TyperGroup

#: the thesis's frequencies, :data:`musclepipe.model.relations.FREQUENCIES_HZ` (a test checks they
#: agree): written out because that module imports numpy, which ``--help`` should not pay for
FREQUENCIES_HZ = (20, 40, 60, 80, 100)

#: why -f takes only these: the thesis gives its force-velocity and force-length tables
#: (§4.3.2.2-4.3.2.3, Tables 4.1-4.2) at these frequencies only, and does not interpolate.
FREQUENCY_REASON = ("the thesis gives fv/fl tables only at 20, 40, 60, 80 and 100 Hz (§4.3.2.2-4.3.2.3); "
                    "for another frequency give its tables with --relations FILE (docs/extending.md)")


def _five() -> str:
    return ", ".join(str(f) for f in FREQUENCIES_HZ)


#: every command's help flags (click's default is --help only)
CONTEXT = {"help_option_names": ["-h", "--help"]}


class FullHelpGroup(TyperGroup):
    """A command group whose ``--help`` lists each command with its whole first sentence,
    wrapped, instead of click's cut at the terminal width ("...")."""

    def format_commands(self, ctx, formatter) -> None:
        rows = []
        for name in self.list_commands(ctx):
            cmd = self.get_command(ctx, name)
            if cmd is not None and not cmd.hidden:
                rows.append((name, first_sentence(cmd.short_help or cmd.help or "")))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


def first_sentence(text: str) -> str:
    """The first sentence of a help text (up to ". " or the first blank line), whole."""
    import re

    para = " ".join(text.strip().split("\n\n")[0].split())
    end = re.search(r"\.\s+(?=[A-Z`])", para)  # not "incl. loads"
    return para if end is None else para[: end.start() + 1]


def complete_model(incomplete: str) -> list[str]:
    """Shell completion of ``-m``: the nine models."""
    return [str(m) for m in range(1, 10) if str(m).startswith(incomplete)]


def complete_frequency(incomplete: str) -> list[str]:
    """Shell completion of ``-f``: the thesis's five frequencies."""
    return [str(f) for f in FREQUENCIES_HZ if str(f).startswith(incomplete)]


def complete_set(incomplete: str) -> list[str]:
    """Shell completion of ``--set``: the parameter names, as ``NAME=``."""
    from musclepipe.model.parameters import BY_NAME

    return [f"{name}=" for name in BY_NAME if name.startswith(incomplete)]


MODEL_METAVAR = "[1-9]"
FREQUENCY_METAVAR = "[" + "|".join(str(f) for f in FREQUENCIES_HZ) + "]"


def _bad(message: str):
    """A typer ``parser``'s refusal: ``typer.BadParameter``, which click reports with the option's
    name and this message (a parser's ValueError it reports by the value alone)."""
    import typer

    return typer.BadParameter(message)


def parse_model(value) -> int:
    """``-m``: a thesis model number 1-9 (typer ``parser``: :func:`_bad` is click's one-line error)."""
    if isinstance(value, int):
        return value
    text = str(value).strip()
    if text.isdigit() and 1 <= int(text) <= 9:
        return int(text)
    raise _bad(f"model {value!r} is not one of 1-9 (`musclepipe models` lists them)")


def parse_frequency(value) -> int:
    """``-f``: a whole number of Hz.  Which ones a run may use depends on its fv/fl tables
    (``--relations``), so membership is checked by :func:`check_frequency` once those are known."""
    if isinstance(value, int):
        return value
    try:
        f = float(str(value).strip())
    except ValueError:
        raise _bad(f"frequency {value!r} is not a number of Hz: {FREQUENCY_REASON}") from None
    if f != f or abs(f) == float("inf") or f != int(f):
        raise _bad(f"frequency {value!r} Hz is not one of {_five()}: {FREQUENCY_REASON}")
    return int(f)


def check_frequency(frequency: int, relations) -> None:
    """Without ``--relations``, a frequency outside the thesis's five is refused with the reason
    (with it, the simulator checks against the file's tables and names the file)."""
    if relations is None and frequency not in FREQUENCIES_HZ:
        from musclepipe.errors import InputError

        raise InputError(f"frequency '{frequency}' Hz is not one of {_five()}: {FREQUENCY_REASON}")


def parse_load(value) -> float:
    """``-l``: a finite load in N."""
    from musclepipe.errors import InputError
    from musclepipe.model.parameters import check_number

    if isinstance(value, float):
        return value
    try:
        return check_number("load", value, "N")
    except InputError as exc:
        raise _bad(str(exc)) from None


def fail(message: str, code: int = 2):
    """Bad input (or a failure, with ``code``): one line ``error: ...`` on stderr, then exit."""
    import typer

    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def one_line_warnings(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` for the console: ``warning: ...`` on one line of stderr."""
    print(f"warning: {message}", file=sys.stderr if file is None else file)


def strict_warnings() -> None:
    """``--strict``: an implausible bare number is an error, not a warning."""
    from musclepipe.model.units import ImplausibleValue

    warnings.simplefilter("error", ImplausibleValue)


#: a usage error -> the line that helps (-d once meant run's duration)
_HINTS = {"No such option: -d": " (-d is --data in every command; run's duration is --duration / -T)"}


#: True in the console script's own process (``main``), not when the app is invoked in-process
#: (``typer.testing.CliRunner``, a notebook): only there may a command end the process at once
CONSOLE = {"process": False}


def end_at_once() -> None:
    """Once this command returns, the console process exits without the interpreter's
    finalisation (:func:`_exit_now`), which with numba, pandas and pyarrow loaded is a
    noticeable part of a short command (docs/performance.md).  For a command whose files are
    all written and closed and whose workers are joined by then, and which leaves nothing to an
    atexit handler (a rerun recording's sink is flushed by one).  In-process nothing changes."""
    if CONSOLE["process"]:
        CONSOLE["end_at_once"] = True


def _exit_now(code: int) -> None:
    """stdout and stderr flushed, then the process ends with ``code`` at once (``os._exit``)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: what Python's own exit would meet
            pass
    os._exit(code)


def console_exit(code: int) -> None:
    """The console script's exit with ``code``: at once after :func:`end_at_once`, else
    ``sys.exit``."""
    if CONSOLE.get("end_at_once"):
        _exit_now(code)
    sys.exit(code)


def exit_interrupted() -> None:
    """Exit 130 now, without the interpreter's finalisation: a signal of the same burst that
    arrives during it could still end the process by SIGINT (-2), although both signals are
    ignored by then (``benchmarks/signals_replay.py`` replays such bursts).  The sweep has
    closed its workers and written every file atomically already.  In-process (a test's
    CliRunner, a notebook) it raises ``typer.Exit(130)``."""
    if not CONSOLE["process"]:
        import typer

        raise typer.Exit(130)
    _exit_now(130)


def run_app(app) -> int:
    """Run the typer ``app``; a usage error (click's, vendored by typer) becomes one line
    ``error: ...`` and exit 2, as every other bad input does."""
    import typer

    warnings.showwarning = one_line_warnings
    try:
        result = app(standalone_mode=False)
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:  # Ctrl-C at a prompt
        print("error: aborted", file=sys.stderr)
        return 130
    except Exception as exc:
        if isinstance(exc, OSError):  # a name too long is bad input wherever it meets the disk
            from musclepipe.cli.oserrors import unexpected_os_error_line

            line = unexpected_os_error_line(exc)
            if line is not None:
                print(line, file=sys.stderr)
                return 2
        if not (hasattr(exc, "format_message") and hasattr(exc, "exit_code")):
            raise  # not a usage error: a bug, shown as one
        message = exc.format_message().replace("\n", " ")
        ctx = getattr(exc, "ctx", None)
        where = f"{ctx.command_path}: " if ctx is not None and getattr(ctx, "command_path", "") else ""
        if message.strip():  # empty: no arguments, the help is already printed
            print(f"error: {where}{message}{_HINTS.get(message, '')}", file=sys.stderr)
        return exc.exit_code
    return result if isinstance(result, int) else 0
