"""The ``musclepipe`` command: a thin layer over :mod:`musclepipe.numerics.solve` and friends.

Bad input prints one line (``error: ...``) to stderr and exits with code 2 (a usage error too:
:func:`musclepipe.cli.options.run_app`); a diverged run exits with code 1.  Nothing is written in
either case.  Conventions (short flags, typed options, tables, progress, units): docs/cli.md.
"""

from __future__ import annotations

import enum
import gc
import sys
import warnings
from pathlib import Path
from typing import List, Optional

import typer

from musclepipe.cli.export_command import register as _register_export
from musclepipe.cli.pipeline_commands import config_option, source, step
from musclepipe.cli.compare_commands import register as _register_compare
from musclepipe.cli.pipeline_commands import register as _register_pipeline
from musclepipe.cli.options import (
    FREQUENCY_METAVAR,
    CONTEXT,
    MODEL_METAVAR,
    FullHelpGroup,
    check_frequency,
    complete_frequency,
    complete_model,
    complete_set,
    parse_frequency,
    parse_load,
    parse_model,
    run_app,
)
from musclepipe.cli.options import fail as _fail
from musclepipe.cli.tabular import Format, emit_markdown, emit_table, format_option
from musclepipe.errors import InputError, MusclepipeError, SimulationDiverged
from musclepipe.model.catalogue import MODELS, End
from musclepipe.model.parameters import BY_NAME, implausible, unknown_name_error
from musclepipe.model.protocols import ReflexPhase
from musclepipe.model.units import ImplausibleValue

app = typer.Typer(cls=FullHelpGroup, context_settings=CONTEXT, invoke_without_command=True,
                  pretty_exceptions_enable=False, rich_markup_mode=None,
                  help="Zeren (2007)'s nine Hill-type muscle models: run, sweep, compare with the thesis.")


def _version(value: bool) -> None:
    if value:
        from musclepipe import __version__

        typer.echo(f"musclepipe {__version__} (Python {sys.version.split()[0]})")
        raise typer.Exit()


@app.callback()
def _root(ctx: typer.Context,
          version: bool = typer.Option(False, "--version", "-V", callback=_version, is_eager=True,
                                       help="print the version and exit")) -> None:
    """Zeren (2007)'s nine Hill-type muscle models: run, sweep, compare with the thesis (docs/cli.md)."""
    if ctx.invoked_subcommand is None:  # bare `musclepipe`: the usage, and success
        typer.echo(ctx.get_help())
        raise typer.Exit(0)


class EndChoice(str, enum.Enum):
    fixed = "fixed"
    free = "free"
    held_then_free = "held-then-free"


class PhaseChoice(str, enum.Enum):
    product = "product"
    integrated = "integrated"




def parse_sets(items: List[str], strict: bool = False) -> dict[str, str]:
    """``NAME=VALUE`` pairs from ``--set`` (``VALUE`` a bare number in the parameter's unit or one
    with a unit, ``30mm``); values are checked by :func:`parameters.resolve`.  A bare number outside
    the parameter's plausible range warns in one line, or is an error with ``strict``."""
    out: dict[str, str] = {}
    names = set(BY_NAME)
    for item in items:
        if "=" not in item:
            raise InputError(f"--set {item!r} is not NAME=VALUE")
        name, value = (s.strip() for s in item.split("=", 1))
        if name not in names:
            raise unknown_name_error(name)
        why = implausible(name, value)
        if why and strict:
            raise InputError(f"{why} (--strict)")
        if why:
            warnings.warn(ImplausibleValue(why), stacklevel=2)
        out[name] = value
    return out


@app.command()
def run(
    model: int = typer.Option(..., "--model", "-m", parser=parse_model, metavar=MODEL_METAVAR, help="thesis model, 1-9",
                              autocompletion=complete_model),
    frequency: int = typer.Option(..., "--frequency", "-f", parser=parse_frequency,
                                  metavar=FREQUENCY_METAVAR, autocompletion=complete_frequency,
                                  help="stimulation frequency, Hz: the thesis's fv/fl tables exist at these five only (others with --relations)"),
    load: float = typer.Option(0.0, "--load", "-l", parser=parse_load, metavar="FLOAT", help="external force ef on Body3, N"),
    out: Path = typer.Option(..., "--out", "-o", help="file to write: .parquet, .csv or .mat (MATLAB; metadata as a struct)"),
    duration: Optional[str] = typer.Option(None, "--duration", "-T", metavar="SECONDS", help="simulated seconds (default: the thesis's for the model)"),
    sets: List[str] = typer.Option([], "--set", "-s", metavar="NAME=VALUE", autocompletion=complete_set, help="parameter override NAME=VALUE, VALUE in the unit of `musclepipe params` or with a unit: 30mm, 0.03m (repeatable)"),
    strict: bool = typer.Option(False, "--strict", help="a bare --set number outside its parameter's plausible range is an error, not a warning"),
    twitch: bool = typer.Option(False, "--twitch", help="single twitch at t = 0 instead of a tetanus"),
    end: Optional[EndChoice] = typer.Option(None, "--end", help="override the model's end condition"),
    reflex_phase: PhaseChoice = typer.Option(PhaseChoice.product, "--reflex-phase", help="how f + Ia drives the stimulus (Models 7-8)"),
    substeps: Optional[str] = typer.Option(None, "--substeps", metavar="N", help="RK4 steps per 1e-4 s interval (default: from the parameters)"),
    rrd: Optional[Path] = typer.Option(None, "--rrd", help="also write a rerun recording (.rrd) laid out like the thesis's scopes"),
    relations: Optional[Path] = typer.Option(None, "--relations", help="fv/fl tables (.toml or .csv) replacing the thesis's at the frequencies they give (docs/extending.md)"),
    excitation: Optional[str] = typer.Option(None, "--excitation", metavar="LEVEL", help="drive the CE by an activation state following this constant excitation, 0-1, instead of the twitch train (docs/extending.md)"),
) -> None:
    """Simulate one model and write one row per sample (1e-4 s) to a Parquet, CSV or MATLAB file.

    Ctrl-C (or SIGTERM) ends it within about a second with exit 130 (143) and nothing written;
    a long run (past ``MUSCLEPIPE_MEMORY_BUDGET`` or 1 GB) is written to .parquet/.csv in slices,
    said on stderr; .mat and --rrd past the budget are refused before it starts (docs/limits.md).
    """
    from musclepipe.cli.run_line import compile_notice
    from musclepipe.cli.run_output import RunOutputs, interruptible

    with interruptible() as stopped:
        try:
            outputs = RunOutputs(out, rrd)  # every path checked before any work
            check_frequency(frequency, relations)
            with compile_notice(model):  # numba's first compile of this model, said on a terminal
                message = _run(outputs, model, frequency, load, duration, parse_sets(sets, strict), twitch, end,
                               reflex_phase, substeps, relations, excitation)
        except SimulationDiverged as exc:
            _fail(str(exc), 1)
        except MusclepipeError as exc:
            _fail(str(exc))
    if stopped.code:
        _fail(f"{stopped.name}: stopped, nothing was written", stopped.code)
    typer.echo(message)


def _run(outputs, model, frequency, load, duration, sets, twitch, end, reflex_phase, substeps, relations,
         excitation=None) -> str:
    """Simulate, write the outputs (all or none; in slices when the run is long,
    :meth:`~musclepipe.cli.run_output.RunOutputs.simulate`) and say what was written."""
    return outputs.simulate(model, frequency, dict(
        load=load, duration=duration, overrides=sets, twitch=twitch, end=None if end is None else End[end.name.upper()],
        reflex_phase=ReflexPhase[reflex_phase.name.upper()], substeps=substeps, relations=relations,
        excitation=excitation,
    ), {"command": " ".join(sys.argv)}, RUN_MEMORY_FACTOR)


#: ``run``'s peak memory in units of its results (the frame, then its Arrow copy's pages as they
#: are written, and the points' windows): 1.06 measured at 200 s (:func:`musclepipe.numerics.limits.holding`),
#: taken as 1.25 for room.
RUN_MEMORY_FACTOR = 1.25


@app.command()
def params(fmt: Format = format_option()) -> None:
    """Print every parameter: the thesis's set, then the named options (twitch factors, excitation-driven activation)."""
    def span(p) -> str:
        return "-" if p.plausible is None else f"{p.plausible[0]:g} - {p.plausible[1]:g}"

    emit_table("parameters (Zeren 2007, then options)", ("name", "value", "unit", "plausible", "source", "description"),
               [(p.name, f"{p.value:g}", p.unit, span(p), p.source, p.description) for p in BY_NAME.values()], fmt, width=180)


@app.command()
def models(fmt: Format = format_option()) -> None:
    """List the nine models and their parts."""
    rows = []
    for m in MODELS.values():
        parts = [n for n in ("fv", "fl", "spindle", "reflex", "hard_stop") if getattr(m, n)]
        rows.append((m.number, m.name, m.end.name.lower(), "+".join(parts) or "-", f"{m.duration_s:g}", m.results))
    emit_table("Zeren (2007)'s nine models", ("model", "name", "end", "parts", "duration (s)", "results"), rows, fmt)


@app.command()
def tables(
    claims: bool = typer.Option(False, "--claims", help="the ledger of the thesis's claims (chapter 5, §6) instead of Tables 5.1-5.5"),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="also write the Markdown to this file"),
    csv: Optional[Path] = typer.Option(None, "--csv", help="with --claims: also write the ledger as CSV"),
    data: Path = typer.Option(Path("data"), "--data", "-d", help="data directory swept with the thesis config"),
    configs: List[str] = config_option("thesis"),
    fmt: Format = format_option(),
) -> None:
    """Reproduce Tables 5.1-5.5 (or the claims; exit 1 if a claim fails) from the runs in DIR, beside the thesis's values.

    On a terminal the tables are drawn (rich); piped, or with --format markdown, they are Markdown."""
    from musclepipe.analysis.tables import (
        claims_frame,
        claims_markdown,
        tables_markdown,
    )

    from musclepipe.cli.progress import busy
    from musclepipe.cli.whole_data import heal_or_refuse

    src = source(data, configs)
    try:
        heal_or_refuse(data, "tables")  # never a partial dataset
        with busy("tables: reading the runs"):
            ledger = claims_frame(src) if claims else None
            text = claims_markdown(ledger) if claims else tables_markdown(src)
    except MusclepipeError as exc:
        _fail(str(exc))
    from musclepipe.cli.sweep_commands import os_error_line
    from musclepipe.pipeline.io import write_atomic, write_bytes_atomic

    try:  # each file whole or not at all
        if claims and csv is not None:
            write_atomic(csv, lambda tmp: ledger.to_csv(tmp, index=False))
        if out is not None:
            write_bytes_atomic(out, text.encode())
    except OSError as exc:
        _fail(os_error_line(exc, "tables"), 1)
    emit_markdown(text, fmt)
    if claims:  # as `compare`: exit 1 on a failing claim, a known deviation (explained, pinned) does not
        from musclepipe.cli.claims_exit import claims_exit

        claims_exit(ledger)


@app.command()
def report(out: Path = typer.Option(Path("reports"), "--out", "-o", help="folder for REPORT.md and REPORT.html"),
           figures_dir: Optional[Path] = typer.Option(None, "--figures", help="figures folder (default: OUT/figures)"),
           comparison: Optional[Path] = typer.Option(None, "--comparison", help="CSV of `musclepipe compare` (default: from --data)"),
           claims: Optional[Path] = typer.Option(None, "--claims", help="CSV of `musclepipe tables --claims --csv` (default: from --data)"),
           quick_release: Optional[Path] = typer.Option(None, "--quick-release", help="folder written by `musclepipe quick-release` (default: from --data)"),
           data: Path = typer.Option(Path("data"), "--data", "-d", help="data directory swept with the thesis and quick-release configs"),
           configs: List[str] = config_option("thesis, quick-release"),
           ) -> None:
    """Write REPORT.md and a self-contained REPORT.html: comparison, claims, findings, figures, provenance."""
    from musclepipe.analysis.report import write_report

    src = source(data, configs)
    r = step("report", "report: writing REPORT.md and REPORT.html", lambda: write_report(
        out, figures_dir, command=" ".join(["musclepipe", *sys.argv[1:]]), comparison=comparison, claims=claims,
        quick_release=quick_release, data=src))
    typer.echo(f"wrote {r['md']} and {r['html']} ({r['figures']} figures; {r['fails']} table cell(s) fail)")


@app.command(name="compile")
def compile_kernels(jobs: int = typer.Option(2, "--jobs", "-j", min=1, help="processes compiling at once")) -> None:
    """Compile the kernel for every model variant into numba's cache (done once; later runs load it)."""
    import time

    from musclepipe.numerics.warmup import compile_all

    from musclepipe.cli.progress import busy

    t0 = time.perf_counter()
    with busy(f"compile: every kernel variant, {jobs} at a time"):
        variants = compile_all(jobs)
    typer.echo(f"compiled {len(variants)} kernel variants (models {', '.join(str(v[0]) for v in variants)}) "
               f"in {time.perf_counter() - t0:.1f} s")


@app.command()
def figures(out: Path = typer.Option(Path("reports/figures"), "--out", "-o", help="folder for the PNGs"),
            data: Path = typer.Option(Path("data"), "--data", "-d",
                                      help="data directory swept with the thesis, figures and quick-release configs"),
            configs: List[str] = config_option("thesis, figures, quick-release"),
            ) -> None:
    """Re-draw the thesis's chapter-5 figures from the runs in DIR (PNG, thesis axes and units)."""
    from musclepipe.analysis.figures import RENDER_STEPS, render_all
    from musclepipe.cli.progress import Steps

    src = source(data, configs)
    try:
        with Steps("figures", RENDER_STEPS) as bar:
            paths = render_all(out, src, progress=bar.advance)  # the PNGs and captions.csv for the report
    except MusclepipeError as exc:
        _fail(str(exc))
    except OSError as exc:  # a full or read-only disk: each file is written whole or not at all
        from musclepipe.cli.sweep_commands import os_error_line

        _fail(os_error_line(exc, "figures"), 1)
    typer.echo(f"wrote {len(paths)} figures to {out}")


def _register_sweep_commands() -> None:
    """`musclepipe sweep` and `musclepipe status` live in :mod:`musclepipe.cli.sweep_commands`."""
    import importlib.util

    if importlib.util.find_spec("musclepipe.cli.sweep_commands") is None:  # not built yet
        return
    from musclepipe.cli.sweep_commands import register

    register(app)


_register_sweep_commands()
_register_export(app)  # `musclepipe export` (musclepipe.cli.export_command)
_register_pipeline(app)  # `configs`, `quick-release`, `reproduce` (musclepipe.cli.pipeline_commands)
_register_compare(app)  # `analyze`, `compare` (musclepipe.cli.compare_commands)
from musclepipe.cli.view_command import register as _register_view  # noqa: E402 (`musclepipe view`)

_register_view(app)
from musclepipe.cli.sensitivity_command import register as _register_sensitivity  # noqa: E402 (docs/sensitivity.md)
_register_sensitivity(app)
from musclepipe.cli.identify_command import register as _register_identify  # noqa: E402 (docs/identify.md)
_register_identify(app)
from musclepipe.cli.design_command import register as _register_design  # noqa: E402 (identify-design)
_register_design(app)


def main() -> None:
    """The console script.  Heavy libraries (numba, pandas, pyarrow, matplotlib, rerun, dask) are
    imported inside the commands that use them, so ``--help`` and light commands start fast."""
    from musclepipe.cli import options

    options.CONSOLE["process"] = True
    try:
        code = run_app(app)  # a usage error is one line too
    finally:
        # Exempt every object alive now from the collections at interpreter exit: with numba and
        # pandas loaded they take a noticeable part of a run (docs/performance.md).  atexit handlers still run
        # (but after a command that ends at once, options.end_at_once); the operating system frees the memory.
        gc.freeze()
    options.console_exit(code)


if __name__ == "__main__":
    main()
