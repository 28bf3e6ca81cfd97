"""``musclepipe identify``: fv and the muscle's parameters from quick-release trials (a thin layer
over :mod:`musclepipe.studies.identify`; docs/identify.md).  Bad input: one line, exit 2; with
``--strict``, a fit that fails the fit check exits 3 (after writing its files)."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

MISFIT_EXIT = 3


def identify(
    trials: Optional[Path] = typer.Argument(None, help="CSV/TSV/TXT, Parquet or MAT: trial, frequency_hz, load_N, release_time_s, time_s, total_length_mm, force_N (other names with --map; units in header brackets)"),
    out: Path = typer.Option(..., "--out", "-o", help="directory for fv.csv, parameters.csv, correlation.csv, trials.csv, forms.csv, summary.txt, summary.json, fit.png"),
    map_: Optional[List[str]] = typer.Option(None, "--map", help="OURS=THEIRS: the file's name for one of our columns (repeatable)"),
    prior: Optional[Path] = typer.Option(None, "--prior", help="PRIORS.toml: free parameters, nominal values, bounds, fv form"),
    data: Optional[Path] = typer.Option(None, "--data", help="take the thesis protocol's trials from this quick-release sweep dataset instead"),
    config: Optional[Path] = typer.Option(None, "--config", help="with --data: every Model 9 run of this protocol config (e.g. configs/identify-protocol.toml) instead of the thesis protocol's"),
    frequency: Optional[int] = typer.Option(None, "--frequency", "-f", help="with --data: the frequency's trials (default 100); with TRIALS: the frequency of a file without a frequency column"),
    rate_hz: float = typer.Option(1000.0, "--rate-hz", help="with --data: resample (decimate) to this rate"),
    length_noise_um: float = typer.Option(1.0, "--length-noise-um", help="with --data: Gaussian length noise added (um)"),
    force_noise: float = typer.Option(0.01, "--force-noise", help="with --data: Gaussian force noise added (fraction of Fmax)"),
    seed: int = typer.Option(0, "--seed", help="with --data: noise seed; also the multi-start seed"),
    noise_length_mm: Optional[float] = typer.Option(None, "--noise-length-mm", help="length noise sd (default: estimated from the hold)"),
    noise_force_n: Optional[float] = typer.Option(None, "--noise-force-n", help="force noise sd (default: estimated from the hold)"),
    starts: int = typer.Option(2, "--starts", help="multi-start: the prior's nominal point and STARTS-1 random points"),
    fv_form: Optional[str] = typer.Option(None, "--fv-form", help="table, hill, spline or auto (default: the prior's, else table)"),
    velocities: Optional[str] = typer.Option(None, "--velocities", help="comma-separated velocities (cm/s) for fv.csv (default: the thesis table's nodes)"),
    covariance: str = typer.Option("prewhitened", "--covariance", help="prewhitened (sandwich, Newey-West per trial and sensor after an AR(1) filter), hac (Newey-West alone) or iid (s^2 (J^T J)^-1)"),
    prior_widen: float = typer.Option(4.0, "--prior-widen", help="a parameter ending on a prior bound is refitted with that bound this many times as far out (1: never)"),
    strict: bool = typer.Option(False, "--strict", help="exit 3 when the fit check fails (the files are written)"),
) -> None:
    """Identify fv/fv(0) (95 % intervals), the force scale and the free parameters of Model 9 from
    measured total length and tendon force, by output-error least squares over all trials."""
    options = dict(locals())  # every option above, by name, for the fit's thread
    from musclepipe.cli.run_output import call_in_thread, interruptible

    with interruptible() as stopped:  # a signal stops the fit, whichever thread is busy (docs/limits.md)
        call_in_thread(lambda: _identify(**options))
    if stopped.code:
        typer.echo(f"error: {stopped.name}: stopped, nothing was written", err=True)
        raise typer.Exit(stopped.code)


def _identify(trials, out, map_, prior, data, config, frequency, rate_hz, length_noise_um, force_noise, seed,
              noise_length_mm, noise_force_n, starts, fv_form, velocities, covariance, prior_widen, strict) -> None:
    from musclepipe.errors import MusclepipeError

    try:
        from musclepipe.errors import InputError
        from musclepipe.studies.identify import load_prior
        from musclepipe.studies.identify.fit import COVARIANCES
        from musclepipe.studies.identify.forms import identify_forms, parse_form
        from musclepipe.studies.identify.outputs import summary_lines, write_outputs
        from musclepipe.studies.identify.rigfile import parse_map
        from musclepipe.studies.identify.trials import read_rig
        from musclepipe.studies.identify.sweepdata import trials_from_config, trials_from_sweep

        from musclepipe.cli.oserrors import check_names

        check_names(out, "--out")  # written after the fit: a name it cannot take is refused first
        if (trials is None) == (data is None):
            raise InputError("give either TRIALS or --data DIR (not both)")
        if (noise_length_mm is None) != (noise_force_n is None):
            raise InputError("give both --noise-length-mm and --noise-force-n, or neither")
        if starts < 1:
            raise InputError(f"--starts {starts} must be >= 1")
        if config is not None and data is None:
            raise InputError("--config goes with --data DIR")
        if covariance not in COVARIANCES:
            raise InputError(f"--covariance {covariance!r} is not one of {', '.join(COVARIANCES)}")
        if not prior_widen >= 1:
            raise InputError(f"--prior-widen {prior_widen!r} must be >= 1")
        if map_ and trials is None:
            raise InputError("--map goes with a TRIALS file")
        pr = load_prior(prior) if prior is not None else None
        form, report_at = parse_form(fv_form, velocities)
        sampling = dict(rate_hz=rate_hz, length_noise_um=length_noise_um, force_noise_frac=force_noise, seed=seed)
        found = {}
        if trials is not None:
            tr, found = read_rig(trials, parse_map(map_), frequency)
        else:
            tr = (trials_from_sweep(data, frequency or 100, **sampling) if config is None else
                  trials_from_config(data, config, frequency or 100, **sampling))
        noise = None if noise_length_mm is None else (noise_length_mm, noise_force_n)
        from musclepipe.studies.identify.limits import check as check_limits

        check_limits(tr, pr, starts)  # trial length, memory, work: refused before any simulation
        res = identify_forms(tr, pr, form, noise=noise, starts=starts, seed=seed, covariance=covariance,
                             prior_widen=prior_widen, velocities=report_at)
        paths = write_outputs(res, out, detected=found)
    except MusclepipeError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2)
    except OSError as exc:  # a full or read-only disk, a name too long: one line
        from musclepipe.cli.oserrors import unexpected_os_error_line
        from musclepipe.cli.sweep_commands import os_error_line

        bad_input = unexpected_os_error_line(exc)
        typer.echo(bad_input or f"error: {os_error_line(exc, 'identify')}", err=True)
        raise typer.Exit(1 if bad_input is None else 2)
    for line in summary_lines(res):
        if not line.startswith("  "):  # the per-trial autocorrelations: summary.txt only
            typer.echo(line, err=line.startswith("warning"))
    typer.echo(f"wrote {', '.join(p.name for p in paths)} to {out}")
    if strict and not res.fits:
        raise typer.Exit(MISFIT_EXIT)


def register(app: typer.Typer) -> None:
    app.command("identify")(identify)
