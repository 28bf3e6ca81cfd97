"""``indices.png``: a bar chart of the indices with their intervals, one panel per output (and
per model/frequency/load case where the study has several)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

CASE = ("model", "frequency_hz", "load_N")
UNITS = {"model": "M{}", "frequency_hz": "{} Hz", "load_N": "{} N"}


def _case_label(key: tuple, cols: list[str]) -> str:
    return ", ".join(UNITS[c].format(f"{v:g}" if isinstance(v, float) else v) for c, v in zip(cols, key))


def plot_indices(indices: pd.DataFrame, path: Path, method: str = "sobol", title: str = "") -> Path:
    """Sobol: S1 and ST bars with their 95 % intervals; Morris: mu* (interval) and sigma."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = [c for c in CASE if c in indices.columns]
    groups = list(indices.groupby(cols, sort=False)) if cols else [((), indices)]
    outputs = list(dict.fromkeys(indices["output"]))
    nrow, ncol = len(outputs), len(groups)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol + 0.8, 2.6 * nrow + 0.6), squeeze=False)
    a, b = ("S1", "ST") if method == "sobol" else ("mu_star", "sigma")
    for j, (key, g) in enumerate(groups):
        key = key if isinstance(key, tuple) else (key,)
        for i, o in enumerate(outputs):
            ax = axes[i][j]
            d = g[g["output"] == o]
            if d.empty:
                ax.set_axis_off()
                ax.text(0.5, 0.5, f"{o}\nnot measured here", ha="center", va="center", fontsize=8,
                        transform=ax.transAxes)
                continue
            pos = np.arange(len(d))
            w = 0.38
            ax.bar(pos - w / 2, d[a], w, yerr=d[f"{a}_conf"], capsize=2, label=a, color="#4477aa")
            err_b = d[f"{b}_conf"] if f"{b}_conf" in d else None
            ax.bar(pos + w / 2, d[b], w, yerr=err_b, capsize=2, label=b, color="#ee6677")
            ax.set_xticks(pos, d["parameter"], rotation=45, ha="right", fontsize=7)
            ax.tick_params(axis="y", labelsize=7)
            ax.axhline(0, color="0.5", lw=0.6)
            dropped = int(d["blocks_dropped"].max()) if "blocks_dropped" in d else 0
            head = o + (f" ({_case_label(key, cols)})" if cols else "")
            ax.set_title(head + (f"\n{dropped} blocks left out" if dropped else ""), fontsize=8)
            if i == 0 and j == 0:
                ax.legend(fontsize=7, frameon=False)
    if title:
        fig.suptitle(f"{title}: {'Sobol indices, 95 % intervals' if method == 'sobol' else 'Morris screening'}",
                     fontsize=9)
    fig.tight_layout()
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path
