"""An identification's files: fv.csv, parameters.csv, correlation.csv, trials.csv, forms.csv,
summary.txt, summary.json, fit.png; each written to a temporary name and moved into place (a reader never sees half a file)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from musclepipe.model.relations import THESIS_RELATIONS
from musclepipe.pipeline.io import save_figure, write_outputs as write_files
from musclepipe.studies.identify import residuals as rs
from musclepipe.studies.identify.fit import Z95
from musclepipe.studies.identify.identification import Identification



def _covariance_note(kind: str, lags) -> str:
    lags = ", ".join(map(str, lags))
    return {"hac": f"  (sandwich, Newey-West meat per trial; lags {lags})",
            "prewhitened": f"  (sandwich, AR(1)-prewhitened Newey-West meat per trial and sensor; lags {lags})"
            }.get(kind, "  (s^2 (J^T J)^-1)")

def fv_table(res: Identification) -> pd.DataFrame:
    half = Z95 * res.fv.sd
    return pd.DataFrame({"velocity_cm_s": res.fv.nodes, "fv_ratio": res.fv.ratios, "ci_low": res.fv.ratios - half,
                         "ci_high": res.fv.ratios + half, "identified": res.fv.identified})


def parameter_table(res: Identification) -> pd.DataFrame:
    """One row per unknown but the fv table's: estimate, 95 % interval, nominal value, and whether
    it ended within 0.5 % of a bound of the prior it was finally fitted with."""
    rows = [{"name": k, "estimate": e, "ci_low": e - Z95 * sd, "ci_high": e + Z95 * sd, "nominal": nom,
             "on_bound": bool((res.outcome.on_bound or {}).get(k, False))}
            for k, (e, sd, nom) in res.outcome.parameters.items()]
    return pd.DataFrame(rows, columns=["name", "estimate", "ci_low", "ci_high", "nominal", "on_bound"])


def correlation_table(res: Identification) -> pd.DataFrame:
    """Correlations of every unknown the data reach (fv unknowns, force scale, parameters)."""
    d = np.sqrt(np.diag(res.uncertainty.cov))
    keep = np.isfinite(d) & (d > 0)
    c = res.uncertainty.cov[np.ix_(keep, keep)] / np.outer(d[keep], d[keep])
    names = [n for n, k in zip(res.fitted.names, keep) if k]
    return pd.DataFrame(c, index=pd.Index(names, name="name"), columns=names)


def trials_table(res: Identification, detected: dict[str, float] | None = None) -> pd.DataFrame:
    """One row per trial: its protocol as the fit used it, and whether its release time was
    detected from the traces (the file had none) or read."""
    detected = detected or {}
    return pd.DataFrame([{"trial": t.name, "frequency_hz": t.frequency_hz, "load_N": t.load_N,
                          "release_time_s": t.release_time_s, "release_detected": t.name in detected,
                          "hold_length_mm": t.hold_length_mm, "samples": t.time_s.size, "rate_hz": t.rate_hz}
                         for t in res.trials])


def forms_table(res: Identification) -> pd.DataFrame:
    cols = ["form", "unknowns", "samples", "ssr", "bic", "residual_to_noise", "fit_ok", "chosen"]
    return pd.DataFrame(list(res.fv.forms) or [res.score()], columns=cols)


def spline_lines(res: Identification) -> list[str]:
    """The spline form's knots and every candidate's cross-validation score (:mod:`.splinecv`)."""
    if not res.fv.spline_cv:
        return []
    chosen = next(c for c in res.fv.spline_cv if c["chosen"])
    lines = [f"spline_knots_cm_s = {', '.join(f'{v:g}' for v in chosen['knots_cm_s'])}  (the lowest leave-one-trial-out "
             "prediction error among the candidates that pass the fit check)"]
    for c in res.fv.spline_cv:
        lines.append(f"spline_cv: {c['knots']} knots in the explored range, {c['unknowns']} unknowns reached: SSR "
                     f"{c['ssr']:.6g}, leave-one-trial-out {c['loto_cv']:.6g} ({c['cv_minus_chosen']:+.4g} +- "
                     f"{c['cv_minus_chosen_se']:.3g} against the chosen), fit check "
                     f"{'passed' if c['fit_ok'] else 'failed'}" + ("  chosen" if c["chosen"] else ""))
    return lines


def summary_lines(res: Identification) -> list[str]:
    fv, ck, u = res.fv, res.check, res.uncertainty
    src = "given" if ck.given else "estimated from the hold"
    lines = [f"frequency_hz = {res.frequency}",
             f"trials = {len(res.trials)}",
             f"fv_form = {fv.form}" + (f"  (auto, by BIC among {', '.join(f['form'] for f in fv.forms)})"
                                       if len(fv.forms) > 1 else ""),
             *spline_lines(res),
             f"noise_length_mm = {ck.levels[0]:.6g}  ({src})",
             f"noise_force_N = {ck.levels[1]:.6g}  ({src})",
             f"residual_to_noise = {ck.ratio_to_noise:.4f}  (length {ck.by_signal[0]:.4f}, "
             f"force {ck.by_signal[1]:.4f})",
             f"explored_filtered_velocity_cm_s = {fv.explored[0]:.4g} .. {fv.explored[1]:.4g}",
             f"identified_nodes_cm_s = {', '.join(f'{v:g}' for v in fv.nodes[fv.identified])}",
             f"start_costs = {', '.join(f'{c:.6g}' for c in res.fitted.starts)}",
             f"covariance = {u.kind}" + _covariance_note(u.kind, ck.lags),
             f"fit_ok = {str(res.fits).lower()}  (each z <= {rs.Z_MISFIT:.3g})"]
    for c in ck.checks:
        lines.append(f"fit_check {c.channel}: noise lag-1 autocorrelation {c.noise_rho:.3f}; variance {c.mean_square:.4f} "
                     f"over {c.n_test} samples, z {c.z_variance:.2f}; low frequency {c.block_ratio:.4f} over "
                     f"{c.n_blocks} blocks of {c.block}, z {c.z_low_frequency:.2f}")
    lines += [f"prior: {n}" for n in res.outcome.widened]
    lines += [f"on_bound: {k}" for k, v in res.outcome.on_bound.items() if v]
    lines.append("residual_autocorrelation (trial, channel: lags " + ", ".join(map(str, rs.LAGS)) + ")")
    lines += [f"  {name}, {ch}: {', '.join(f'{v:+.3f}' for v in a)}" for name, ch, a in ck.acf]
    lines.append(f"seconds = {res.fitted.seconds:.1f}  (simulate_batch calls: {res.fitted.evaluations})")
    w = res.warning()
    return lines + ([w] if w else [])


def summary_json(res: Identification) -> dict:
    """The machine-readable summary: fit_ok, the fit check, the autocorrelations, the bounds."""
    fv, ck, out = res.fv, res.check, res.outcome
    return {"frequency_hz": res.frequency, "trials": len(res.trials), "fit_ok": bool(res.fits), "fv_form": fv.form,
            "forms": list(fv.forms) or [res.score()],
            **({"spline_cv": list(fv.spline_cv)} if fv.spline_cv else {}),
            "covariance": res.uncertainty.kind, "newey_west_lags": [int(v) for v in ck.lags],
            "noise_length_mm": ck.levels[0], "noise_force_N": ck.levels[1], "noise_given": ck.given,
            "residual_to_noise": ck.ratio_to_noise,
            "fit_check": [{"channel": c.channel, "noise_rho": c.noise_rho, "n_test": c.n_test,
                           "mean_square": c.mean_square, "z_variance": c.z_variance, "block": c.block,
                           "n_blocks": c.n_blocks, "block_ratio": c.block_ratio,
                           "z_low_frequency": c.z_low_frequency, "ok": c.ok} for c in ck.checks],
            "z_threshold": rs.Z_MISFIT,
            "residual_autocorrelation": [{"trial": n, "channel": ch, "lags": list(rs.LAGS),
                                          "acf": [float(v) for v in a]} for n, ch, a in ck.acf],
            "explored_filtered_velocity_cm_s": list(map(float, fv.explored)),
            "identified_nodes_cm_s": [float(v) for v in fv.nodes[fv.identified]],
            "on_bound": [k for k, v in out.on_bound.items() if v],
            "bounds": {k: list(v) for k, v in out.bounds.items()},
            "prior_widened": list(out.widened), "seconds": res.fitted.seconds}


def plot(res: Identification, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    colours = plt.cm.viridis(np.linspace(0, 0.9, len(res.trials)))
    for t, L, F, c in zip(res.trials, res.fitted.sim.length, res.fitted.sim.force, colours):
        w = t.time_s >= t.release_time_s - 0.02
        rel = t.time_s[w] - t.release_time_s
        axes[0].plot(rel * 1e3, t.length_mm[w], ".", ms=1.5, color=c, alpha=0.5)
        axes[0].plot(rel * 1e3, L[w], "-", lw=1, color=c, label=f"{t.load_N:.3g} N")
        axes[1].plot(t.time_s, t.force_N, ".", ms=1, color=c, alpha=0.35)
        axes[1].plot(t.time_s, F, "-", lw=0.8, color=c)
    axes[0].set(xlabel="time after release (ms)", ylabel="total length (mm)",
                title="length: data (dots), fit (lines)")
    axes[0].legend(fontsize=7, title="load", title_fontsize=7)
    axes[1].set(xlabel="time (s)", ylabel="tendon force (N)", title="force: data (dots), fit (lines)")
    ax = axes[2]
    if res.frequency in THESIS_RELATIONS.fv:
        x, y = THESIS_RELATIONS.fv[res.frequency]
        y0 = float(THESIS_RELATIONS.fv_factor(res.frequency, 0.0))
        ax.plot(x, np.array(y) / y0, "k--", lw=1, label="thesis table")
    half = Z95 * res.fv.sd
    ok = np.isfinite(half)
    ax.fill_between(res.fv.nodes[ok], (res.fv.ratios - half)[ok], (res.fv.ratios + half)[ok], color="C1", alpha=0.3,
                    label="95 % interval")
    ax.plot(res.fv.nodes, res.fv.ratios, "C1-", lw=1)
    ax.plot(res.fv.nodes[res.fv.identified], res.fv.ratios[res.fv.identified], "C1o", label="identified")
    ax.plot(res.fv.nodes[~res.fv.identified], res.fv.ratios[~res.fv.identified], "C1x", label="not identified")
    ax.axvspan(*res.fv.explored, color="C0", alpha=0.08, label="explored velocity")
    ax.set(xlabel="filtered CE velocity (cm/s)", ylabel="fv / fv(0)", ylim=(-0.6, 2.0),
           title=f"fv estimate, {res.frequency} Hz (residual/noise {res.check.ratio_to_noise:.3g})")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)  # whole or not at all
    plt.close(fig)


def write_outputs(res: Identification, out: str | Path, detected: dict[str, float] | None = None) -> list[Path]:
    """Every file into ``out``; ``detected``: the release times found in the traces (trials.csv)."""
    out = Path(out)
    writers = {"fv.csv": lambda p: fv_table(res).to_csv(p, index=False),
               "parameters.csv": lambda p: parameter_table(res).to_csv(p, index=False),
               "correlation.csv": lambda p: correlation_table(res).to_csv(p),
               "trials.csv": lambda p: trials_table(res, detected).to_csv(p, index=False),
               "forms.csv": lambda p: forms_table(res).to_csv(p, index=False),
               "summary.txt": lambda p: p.write_text("\n".join(summary_lines(res)) + "\n"),
               "summary.json": lambda p: p.write_text(json.dumps(summary_json(res), indent=1) + "\n")}
    paths = write_files(out, writers)  # all renamed into place only once every one is written
    plot(res, out / "fit.png")  # save_figure: atomic too (it names the format by the suffix, not a .tmp)
    return [*paths, out / "fit.png"]
