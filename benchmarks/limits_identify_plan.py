"""The size of ``identify``'s largest simulation (one Jacobian) for the designed protocol
(configs/identify-protocol.toml) and the thesis's (7 trials of 2 s, released at 1 s), with the
default prior: what :data:`musclepipe.studies.identify.limits.MAX_STEPS` is set against
(docs/limits.md).  No simulation is run.  ``python benchmarks/limits_identify_plan.py``"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from musclepipe.studies.identify import default_prior
from musclepipe.studies.identify.limits import MAX_STEPS, plan
from musclepipe.studies.identify.trials import Trial

ROOT = Path(__file__).resolve().parents[1]


def trial(name: str, duration: float, release: float, load: float, rate: float = 1000.0) -> Trial:
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate)  # only the times matter for the size
    return Trial(name, 100, load, release, t, np.full(t.size, 100.0), np.zeros(t.size))


def main() -> None:
    cfg = tomllib.loads((ROOT / "configs" / "identify-protocol.toml").read_text())["sweep"]
    designed = [trial(f"grid{i}-load{j}", g["duration"], cfg["release_time"], load)
                for i, g in enumerate(cfg["grid"]) for j, load in enumerate(g["loads"])]
    thesis = [trial(f"thesis{j}", 2.0, 1.0, 1.0) for j in range(7)]
    for name, trials in (("designed protocol", designed), ("thesis protocol", thesis)):
        p = plan(trials, default_prior(), starts=2)
        print(f"{name}: {p.trials} trials, {p.samples:,} samples at {p.substeps} substeps, {p.runs} runs a Jacobian: "
              f"{p.steps:.3g} RK4 lane-steps ({MAX_STEPS / p.steps:.0f}x below MAX_STEPS), {p.bytes / 1e6:.0f} MB")


if __name__ == "__main__":
    main()
