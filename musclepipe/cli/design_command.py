"""``musclepipe identify-design``: search a quick-release protocol by the identify fit's Fisher
information (a thin layer over :mod:`musclepipe.studies.identify.search`; docs/identify.md).
Bad input: one line, exit 2."""

from __future__ import annotations

from pathlib import Path

import typer


def _numbers(option: str, text: str) -> tuple[float, ...]:
    from musclepipe.errors import InputError

    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"{option} {text!r}: expected comma-separated numbers") from None
    if not values or not all(abs(v) < float("inf") for v in values):
        raise InputError(f"{option} {text!r}: expected finite numbers")
    return values


def identify_design(
    out: Path = typer.Option(..., "--out", "-o", help="directory for protocol.toml, widths.csv, search.csv, summary.txt, design.png"),
    frequency: int = typer.Option(100, "--frequency", "-f", help="stimulation frequency (Hz)"),
    trials: int = typer.Option(7, "--trials", help="trials in the protocol (the thesis's seven by default)"),
    muscles: int = typer.Option(4, "--muscles", help="design muscles: the nominal one and MUSCLES-1 plausible others"),
    criterion: str = typer.Option("sum", "--criterion", help="sum (mean log half-width over the target nodes) or max (the worst node)"),
    target: str = typer.Option("-20,20", "--target", help="velocity range to identify fv over (cm/s), LOW,HIGH"),
    clamps: str = typer.Option("35,40,45,50,55,57.5", "--clamps-mm", help="clamp settings searched: the CE's initial length (mm)"),
    loads: str = typer.Option("", "--loads", help="load fractions of the hold's isometric force searched (default -1.5..2.5 by 0.25)"),
    releases: str = typer.Option("0.75,1.0", "--release-times", help="release times searched (s), each at --phases"),
    phases: str = typer.Option("0,0.5", "--phases", help="release phases within the stimulus period searched"),
    seed: int = typer.Option(0, "--seed", help="seed of the design muscles other than the nominal one"),
    config_out: Path = typer.Option(None, "--config-out", help="also write the protocol config here (e.g. configs/identify-protocol.toml)"),
) -> None:
    """Design a quick-release protocol (clamp settings, loads incl. assisting and above-isometric,
    release time, record lengths) that pins fv/fv(0) over the target velocities, and compare it
    with the thesis protocol, by the Fisher information of `musclepipe identify`'s fit."""
    from musclepipe.errors import MusclepipeError

    try:
        from musclepipe.errors import InputError
        from musclepipe.studies.identify.designout import header, summary_lines, write_outputs
        from musclepipe.studies.identify.design import nominal_muscle
        from musclepipe.studies.identify.protocol import to_config
        from musclepipe.studies.identify.search import Budget, search

        lo_hi = _numbers("--target", target)
        if len(lo_hi) != 2:
            raise InputError(f"--target {target!r}: expected LOW,HIGH")
        extra = {"load_fractions": _numbers("--loads", loads)} if loads else {}
        budget = Budget(clamps_mm=_numbers("--clamps-mm", clamps), release_times=_numbers("--release-times", releases),
                        phases=_numbers("--phases", phases), trials=trials, target_cm_s=lo_hi, criterion=criterion,
                        muscles=muscles, seed=seed, **extra)
        from musclepipe.model.relations import THESIS_RELATIONS

        if frequency not in THESIS_RELATIONS.fv:
            raise InputError(f"--frequency {frequency}: no thesis fv table (one of "
                             f"{', '.join(map(str, sorted(THESIS_RELATIONS.fv)))} Hz)")
        d = search(budget, nominal_muscle(frequency), progress=lambda line: typer.echo(line, err=True))
        paths = write_outputs(d, out)
        if config_out is not None:
            config_out.write_text(to_config(d.chosen.protocol, d.fiso_by_hold, header(d)))
            paths.append(config_out)
    except MusclepipeError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2)
    for line in summary_lines(d):
        typer.echo(line)
    typer.echo(f"wrote {', '.join(str(p) for p in paths)}")


def register(app: typer.Typer) -> None:
    app.command("identify-design")(identify_design)
