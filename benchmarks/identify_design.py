"""Issue 13 item 5, in part (not a test): ``python benchmarks/identify_design.py [--figure PATH]``.

Compares quick-release protocols at 100 Hz by the 95 % half-widths of fv/fv(0) that the
identify fit's Fisher information predicts at the thesis's nominal muscle, 1 um and 1 % Fmax
noise at 1 kHz (:func:`musclepipe.studies.identify.design.fisher_widths`): the thesis protocol
(held at 50 mm, loads 0.05-0.95 Fmax) against the wide protocol of the quick-release analysis
(CE held at Lo, loads Fiso - b u for u = -0.5..0.5 m/s, assisting and above-isometric) and a
seven-load version of it.  Candidates are evaluated, not optimised.  Prints Markdown, draws the
widths per node (default docs/identify-protocol.png).
"""

from __future__ import annotations

import argparse

import numpy as np

from musclepipe.studies.identify.design import Protocol, fisher_widths, nominal_muscle
from musclepipe.studies.identify.synthetic import LOAD_FRACTIONS, isometric_force

HOLD_LO_M = 0.060053822  # configs/quick-release.toml: the CE at Lo during the hold at 100 Hz
B = 49.0  # pe_damping (N s/m), §4.3.1
WIDE_U = (-0.5, -0.4, -0.3, -0.2, -0.1, -0.05, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
WIDE7_U = (-0.4, -0.2, -0.1, 0.1, 0.2, 0.4, 0.5)


def protocols():
    m = nominal_muscle()
    fmax = isometric_force(m)
    fiso = isometric_force(m, HOLD_LO_M)
    return [Protocol("thesis", tuple(q * fmax for q in LOAD_FRACTIONS)),
            Protocol("wide, 12 loads", tuple(fiso - B * u for u in WIDE_U), HOLD_LO_M),
            Protocol("wide, 7 loads", tuple(fiso - B * u for u in WIDE7_U), HOLD_LO_M)]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--figure", default="docs/identify-protocol.png")
    args = ap.parse_args()
    results = [fisher_widths(p) for p in protocols()]
    nodes = results[0].nodes
    print("| node (cm/s) | " + " | ".join(r.protocol.name for r in results) + " |")
    print("|---|" + "---|" * len(results))
    for i, v in enumerate(nodes):
        cells = [f"{r.half_width[i]:.2g}{'' if r.explored[i] else ' (outside)'}" for r in results]
        print(f"| {v:g} | " + " | ".join(cells) + " |")
    for r in results:
        print(f"\n{r.protocol.name}: loads {', '.join(f'{q:.3g}' for q in r.protocol.loads_N)} N, hold CE "
              f"{'40 mm (thesis)' if r.protocol.hold_ce_m is None else f'{r.protocol.hold_ce_m * 1e3:.3f} mm'}, "
              f"explored filtered velocity {r.vf_range[0]:.3g} .. {r.vf_range[1]:.3g} cm/s")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for k, r in enumerate(results):
        ax.semilogy(nodes + 0.4 * (k - 1), np.maximum(r.half_width, 1e-6), "o-", label=r.protocol.name)
        ax.semilogy(nodes[~r.explored] + 0.4 * (k - 1), np.maximum(r.half_width[~r.explored], 1e-6), "kx", ms=5)
    ax.axhline(0.03, color="grey", ls="--", lw=1, label="identified if below (and explored)")
    ax.set(xlabel="fv node (cm/s)", ylabel="95 % half-width of fv/fv(0)",
           title="Fisher-information widths, 100 Hz, 1 um and 1 % Fmax at 1 kHz (x: outside explored range)")
    ax.title.set_fontsize(8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.figure, dpi=110)
    print(f"\nwrote {args.figure}")


if __name__ == "__main__":
    main()
