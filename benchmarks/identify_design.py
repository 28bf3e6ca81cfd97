"""The quick-release protocol search of docs/identify.md (not a test): ``python benchmarks/identify_design.py [--config PATH]``.

Evaluates three quick-release protocols at 100 Hz by what the identify fit's Fisher information
predicts at the thesis's nominal muscle (1 um and 1 % of the thesis clamp's Fmax, 1 kHz;
:func:`musclepipe.studies.identify.design.fisher_widths`), and by how far each drives the CE:
the thesis protocol; the hand-made wide protocol that was shipped before the search (CE at Lo
during the hold, loads Fiso - b u for u = -0.4 .. 0.5 m/s, 0.2 s records); and the config that
``musclepipe identify-design`` wrote (default configs/identify-protocol.toml).  Then the clamp's
edge: the CE's length during the hold on 40 hidden muscles (seeds 0-39) at clamps near 60.2 mm,
beyond which the CE starts outside fl's support and never builds force.  Prints Markdown.
"""

from __future__ import annotations

import argparse

import numpy as np

from musclepipe.model.parameters import resolve
from musclepipe.studies.identify.design import information, nominal_muscle
from musclepipe.studies.identify.protocol import Protocol, TrialDesign, from_config, thesis_protocol
from musclepipe.studies.identify.search import Budget, hold_ratio, score
from musclepipe.studies.identify.synthetic import hidden_muscle, isometric_force, protocol_frames

HOLD_LO_M = 0.060053822  # configs/quick-release.toml: the CE at Lo during the hold at 100 Hz
WIDE7_U = (-0.4, -0.2, -0.1, 0.1, 0.2, 0.4, 0.5)  # m/s: the hand-made protocol's nominal damper velocities


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default="configs/identify-protocol.toml")
    args = ap.parse_args()
    m = nominal_muscle()
    b = resolve()["pe_damping"]
    fiso = isometric_force(m, HOLD_LO_M)
    wide = Protocol("hand-made wide, 7 loads", tuple(TrialDesign((fiso - b * u) / fiso, HOLD_LO_M, 0.2) for u in WIDE7_U))
    designed = from_config(args.config, lambda ce, r: isometric_force(m, ce, r))
    protocols = [thesis_protocol(), wide, Protocol("designed", designed.trials, designed.release_s)]
    results = [information(p, m).widths(range(len(p.trials))) for p in protocols]
    nodes = results[0].nodes
    print("| node (cm/s) | " + " | ".join(r.protocol.name for r in results) + " |")
    print("|---|" + "---|" * len(results))
    for i, v in enumerate(nodes):
        cells = [f"{r.half_width[i]:.2g}{'' if r.explored[i] else ' (outside)'}" for r in results]
        print(f"| {v:g} | " + " | ".join(cells) + " |")
    lo_mm = resolve()["ce_optimal_length"] * 1e3
    print("\n| protocol | explored filtered velocity (cm/s) | CE length after the release, min .. max (Lo) | "
          "criterion (sum, nominal muscle) |\n|---|---|---|---|")
    for p, r in zip(protocols, results):
        frames = protocol_frames(m, p, refine=1, columns=("ce_length_mm",))
        ce = np.concatenate([f["ce_length_mm"].to_numpy()[f["time_s"].to_numpy() >= p.release_s] for f in frames])
        print(f"| {p.name} | {r.vf_range[0]:.3g} .. {r.vf_range[1]:.3g} | {ce.min() / lo_mm:.2f} .. {ce.max() / lo_mm:.2f} "
              f"| {score(r, Budget()):.2f} |")
    print("\n| clamp (CE initial, mm) | CE during the hold, 40 hidden muscles, min .. max (Lo) | muscles beyond 1.3 Lo |")
    print("|---|---|---|")
    muscles = [hidden_muscle(np.random.default_rng(s)) for s in range(40)]
    for c in (57.5, 58.5, 59.0, 60.0):
        ratios = np.array([hold_ratio(h, c * 1e-3) for h in muscles])
        print(f"| {c:g} | {ratios.min():.3f} .. {ratios.max():.3f} | {int(np.sum(ratios > 1.3))} |")
    print("\n(\"outside\": the node lies outside the filtered velocities the protocol explores, so it would not be "
          "claimed identified; 2 is the prior's width, i.e. no information.  fl is 0 outside 0.6 .. 1.4 Lo.)")


if __name__ == "__main__":
    main()
