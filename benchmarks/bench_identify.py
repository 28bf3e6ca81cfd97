"""Benchmark of `identify` (not a test): ``python benchmarks/bench_identify.py [--repeats N] [--starts S]``.

Seven trials of 1.2 s at 1 kHz (the thesis protocol at 100 Hz on a hidden
muscle, 1 um and 1 % Fmax noise) identified in <= 60 s on 2 cores.  Measured after the kernels
are compiled (a warm-up fit on another seed first), wall time of :func:`identify` alone, and
for reference the CPU time of the process over the same call (the load of a shared machine
shows as wall > CPU / cores).  Prints Markdown.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from musclepipe.studies.identify import identify
from musclepipe.studies.identify.synthetic import hidden_muscle, thesis_trials


def case(seed: int):
    rng = np.random.default_rng(seed)
    muscle = hidden_muscle(rng)
    return muscle, thesis_trials(muscle, rng)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--starts", type=int, default=2)
    args = ap.parse_args()
    _, warm = case(999)
    identify(warm[:2], starts=1, max_nfev=2)  # compile the kernels
    print(f"| seed | trials x samples | starts | wall s | CPU s | simulate_batch calls | residual/noise | "
          f"fv(5.5) error |\n|---|---|---|---|---|---|---|---|")
    for seed in range(1, 1 + args.repeats):
        muscle, trials = case(seed)
        c0, t0 = time.process_time(), time.perf_counter()
        res = identify(trials, starts=args.starts, seed=seed)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        i = int(np.flatnonzero(res.fv.nodes == 5.5)[0])
        err = res.fv.ratios[i] - muscle.ratios[i]
        print(f"| {seed} | {len(trials)} x {trials[0].time_s.size} | {args.starts} | {wall:.1f} | {cpu:.1f} | "
              f"{res.fitted.evaluations} | {res.check.ratio_to_noise:.4f} | {err:+.2e} |")
    print(f"\n{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
