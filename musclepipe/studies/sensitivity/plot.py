"""The indices as figures readable at page width: one figure per model (``indices-model1.png``, ...)
where the study has several models, else ``indices.png``; in each, a row of panels per output and
a column per frequency/load case, horizontal bars (the parameter names read across, unrotated),
S1 and ST (Morris: mu* and sigma) with their 95 % intervals.  An index that is not converged
between N/2 and N (``converged`` in indices.csv) is drawn hatched."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

CASE = ("model", "frequency_hz", "load_N")
UNITS = {"model": "Model {}", "frequency_hz": "{} Hz", "load_N": "{} N"}
#: page width (inches) of an A4/Letter page inside its margins: the figure is drawn at its size
PAGE_WIDTH = 7.0


def _case_label(key: tuple, cols: list[str]) -> str:
    return ", ".join(UNITS[c].format(f"{v:g}" if isinstance(v, float) else v) for c, v in zip(cols, key))


def figure_names(indices: pd.DataFrame) -> list[tuple[object, str]]:
    """(model or None, file name) of each figure the indices make."""
    if "model" in indices.columns:
        return [(m, f"indices-model{m}.png") for m in dict.fromkeys(indices["model"])]
    return [(None, "indices.png")]


def plot_indices(indices: pd.DataFrame, folder: Path, method: str = "sobol", title: str = "") -> list[Path]:
    """Write the figures of :func:`figure_names` into ``folder``; their paths."""
    paths = []
    for model, name in figure_names(indices):
        part = indices if model is None else indices[indices["model"] == model]
        head = f"{title}, Model {model}" if model is not None else title
        paths.append(_plot(part, Path(folder) / name, method, head))
    return paths


def _plot(indices: pd.DataFrame, path: Path, method: str, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = [c for c in CASE[1:] if c in indices.columns]
    groups = list(indices.groupby(cols, sort=False)) if cols else [((), indices)]
    outputs = list(dict.fromkeys(indices["output"]))
    names = list(dict.fromkeys(indices["parameter"]))
    nrow, ncol = len(outputs), len(groups)
    height = 0.16 * len(names) + 0.55
    fig, axes = plt.subplots(nrow, ncol, figsize=(PAGE_WIDTH, height * nrow + 0.5), squeeze=False, sharey=True)
    a, b = ("S1", "ST") if method == "sobol" else ("mu_star", "sigma")
    pos = np.arange(len(names))
    for j, (key, g) in enumerate(groups):
        key = key if isinstance(key, tuple) else (key,)
        for i, o in enumerate(outputs):
            ax = axes[i][j]
            d = g[g["output"] == o].set_index("parameter").reindex(names)
            if d[a].isna().all():
                ax.text(0.5, 0.5, f"{o}: not measured here", ha="center", va="center", fontsize=8,
                        transform=ax.transAxes)
                ax.set_xticks([])
                continue
            h = 0.4
            hatch = ["////" if c is False or c == 0 else "" for c in d.get("converged", pd.Series(True, index=d.index))]
            ax.barh(pos - h / 2, d[a], h, xerr=d[f"{a}_conf"], capsize=1.5, label=a, color="#4477aa",
                    error_kw=dict(lw=0.7), hatch=hatch)
            err_b = d[f"{b}_conf"] if f"{b}_conf" in d else None
            ax.barh(pos + h / 2, d[b], h, xerr=err_b, capsize=1.5, label=b, color="#ee6677", error_kw=dict(lw=0.7),
                    hatch=hatch)
            ax.set_yticks(pos, names, fontsize=7)
            ax.tick_params(axis="x", labelsize=7)
            ax.axvline(0, color="0.5", lw=0.6)
            if method == "sobol":
                ax.set_xlim(min(-0.05, float(np.nanmin(d[a] - d[f"{a}_conf"]))), max(1.0, float(np.nanmax(d[a]))))
            dropped = int(d["blocks_dropped"].max()) if "blocks_dropped" in d else 0
            head = o + (f" ({_case_label(key, cols)})" if cols else "")
            ax.set_title(head + (f", {dropped} blocks left out" if dropped else ""), fontsize=8)
    label = "Sobol indices, 95 % intervals" if method == "sobol" else "Morris screening"
    axes[0][0].invert_yaxis()  # shared: once, the first parameter on top
    fig.suptitle(f"{title}: {label}" + ("; hatched: not converged between N/2 and N" if method == "sobol" else ""),
                 fontsize=9, x=0.01, ha="left")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in ("#4477aa", "#ee6677")]
    fig.legend(handles, [a, b], loc="upper right", ncol=2, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.3 / fig.get_figheight()))
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=150)
    plt.close(fig)
    tmp.replace(path)
    return path
