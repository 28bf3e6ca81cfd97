"""An identification's files: fv.csv, parameters.csv, correlation.csv, summary.txt, fit.png."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from musclepipe.model.relations import THESIS_RELATIONS
from musclepipe.pipeline.io import save_figure, write_bytes_atomic, write_csv_atomic
from musclepipe.studies.identify.fit import Z95, Identification


def fv_table(res: Identification) -> pd.DataFrame:
    half = Z95 * res.ratio_sd
    return pd.DataFrame({"velocity_cm_s": res.nodes, "fv_ratio": res.ratios, "ci_low": res.ratios - half,
                         "ci_high": res.ratios + half, "identified": res.identified})


def parameter_table(res: Identification) -> pd.DataFrame:
    rows = [{"name": k, "estimate": e, "ci_low": e - Z95 * sd, "ci_high": e + Z95 * sd, "nominal": nom}
            for k, (e, sd, nom) in res.parameters.items()]
    return pd.DataFrame(rows, columns=["name", "estimate", "ci_low", "ci_high", "nominal"])


def correlation_table(res: Identification) -> pd.DataFrame:
    """Correlations of every unknown the data reach (fv unknowns, force scale, parameters)."""
    d = np.sqrt(np.diag(res.cov))
    keep = np.isfinite(d) & (d > 0)
    c = res.cov[np.ix_(keep, keep)] / np.outer(d[keep], d[keep])
    names = [n for n, k in zip(res.names, keep) if k]
    return pd.DataFrame(c, index=pd.Index(names, name="name"), columns=names)


def summary_lines(res: Identification) -> list[str]:
    src = "given" if res.noise_given else "estimated from the hold"
    lines = [f"frequency_hz = {res.frequency}",
             f"trials = {len(res.trials)}",
             f"noise_length_mm = {res.noise[0]:.6g}  ({src})",
             f"noise_force_N = {res.noise[1]:.6g}  ({src})",
             f"residual_to_noise = {res.ratio_to_noise:.4f}  (length {res.ratio_by_signal[0]:.4f}, "
             f"force {res.ratio_by_signal[1]:.4f})",
             f"explored_filtered_velocity_cm_s = {res.vf_range[0]:.4g} .. {res.vf_range[1]:.4g}",
             f"identified_nodes_cm_s = {', '.join(f'{v:g}' for v in res.nodes[res.identified])}",
             f"start_costs = {', '.join(f'{c:.6g}' for c in res.starts)}",
             f"seconds = {res.seconds:.1f}  (simulate_batch calls: {res.evaluations})"]
    w = res.warning()
    return lines + ([w] if w else [])


def plot(res: Identification, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    colours = plt.cm.viridis(np.linspace(0, 0.9, len(res.trials)))
    for t, L, F, c in zip(res.trials, res.sim.length, res.sim.force, colours):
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
    half = Z95 * res.ratio_sd
    ok = np.isfinite(half)
    ax.fill_between(res.nodes[ok], (res.ratios - half)[ok], (res.ratios + half)[ok], color="C1", alpha=0.3,
                    label="95 % interval")
    ax.plot(res.nodes, res.ratios, "C1-", lw=1)
    ax.plot(res.nodes[res.identified], res.ratios[res.identified], "C1o", label="identified")
    ax.plot(res.nodes[~res.identified], res.ratios[~res.identified], "C1x", label="not identified")
    ax.axvspan(*res.vf_range, color="C0", alpha=0.08, label="explored velocity")
    ax.set(xlabel="filtered CE velocity (cm/s)", ylabel="fv / fv(0)", ylim=(-0.6, 2.0),
           title=f"fv estimate, {res.frequency} Hz (residual/noise {res.ratio_to_noise:.3g})")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)  # whole or not at all
    plt.close(fig)


def write_outputs(res: Identification, out: str | Path) -> list[Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / n for n in ("fv.csv", "parameters.csv", "correlation.csv", "summary.txt", "fit.png")]
    write_csv_atomic(fv_table(res), paths[0], index=False)  # each file whole or not at all
    write_csv_atomic(parameter_table(res), paths[1], index=False)
    write_csv_atomic(correlation_table(res), paths[2])
    write_bytes_atomic(paths[3], ("\n".join(summary_lines(res)) + "\n").encode())
    plot(res, paths[4])
    return paths
