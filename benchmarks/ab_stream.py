"""A/B of the kernel's speed between two source trees (not a test), for the resumable
kernel (``musclepipe.numerics.sliced``): ``python benchmarks/ab_stream.py BASE_DIR NEW_DIR [ROUNDS [BASE_CACHE NEW_CACHE]]``.

Each round runs, in a fresh process per tree (alternated, so both meet the machine's load
alike), the best of several calls of: one Model-4 run (100 Hz, 5 N, 2 s, ``simulate``), and the
96-load Model-4 batch with all 19 columns and with 2 columns (``simulate_batch``).  A tree is a
folder holding a ``musclepipe`` package; each gets its own NUMBA_CACHE_DIR (temporary ones
unless given).  Prints each
measure's best rate of each tree over all rounds (CPU time of the process, time.process_time: the
machine this was written on is shared, and wall time there moved 2-3x between calls) and their ratio NEW/BASE, and the per-round
ratios with their median.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile

CHILD = r"""
import json, time, numpy as np, musclepipe as mp
def best(fn, n):
    b = 1e9
    for _ in range(n):
        t0 = time.process_time(); fn(); b = min(b, time.process_time() - t0)
    return b
specs = [mp.RunSpec(100, x) for x in np.linspace(0.0, 10.0, 96)]
mp.simulate(4, 100, 5.0, 2.0); mp.simulate_batch(4, specs[:2], 2.0)
out = {"single": 2.0 / best(lambda: mp.simulate(4, 100, 5.0, 2.0), 15),
       "batch_all": 192.0 / best(lambda: mp.simulate_batch(4, specs, 2.0), 3),
       "batch_2": 192.0 / best(lambda: mp.simulate_batch(4, specs, 2.0, columns=("se_force_N", "ce_length_mm")), 3)}
print(json.dumps(out))
"""


def measure(tree: str, cache: str) -> dict:
    env = dict(os.environ, PYTHONPATH=tree, NUMBA_CACHE_DIR=cache)
    res = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    base, new = sys.argv[1], sys.argv[2]
    rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    with tempfile.TemporaryDirectory() as tb, tempfile.TemporaryDirectory() as tn:
        cb, cn = (sys.argv[4], sys.argv[5]) if len(sys.argv) > 5 else (tb, tn)
        measure(base, cb), measure(new, cn)  # compile both into their caches
        ratios: dict[str, list[float]] = {}
        best: dict[str, list[float]] = {}
        for _ in range(rounds):
            a, b = measure(base, cb), measure(new, cn)
            print(json.dumps({"base": a, "new": b}), flush=True)
            for k in a:
                ratios.setdefault(k, []).append(b[k] / a[k])
                best[k] = [max(best.get(k, [0, 0])[0], a[k]), max(best.get(k, [0, 0])[1], b[k])]
        for k, (x, y) in best.items():  # the least disturbed call of each, over all rounds
            print(f"{k}: best base {x:,.1f}, best new {y:,.1f} simulated s per CPU s; new/base {y / x:.3f}")
        for k, r in ratios.items():
            print(f"{k}: new/base {', '.join(f'{x:.3f}' for x in r)}; median {statistics.median(r):.3f}")


if __name__ == "__main__":
    main()
