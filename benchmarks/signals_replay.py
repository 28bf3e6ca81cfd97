"""Replay the random signal bursts of ``tests/test_sweep_signals.py`` (not a test):
``python benchmarks/signals_replay.py [N]``.

Each attempt starts the test's 2,000-run sweep (``--jobs 2``), waits for its manifest, sleeps
0-0.6 s, sends 2-4 SIGINT/SIGTERM to its process group with 0.01-0.15 s between them (drawn from
``random.Random(attempt)``), and counts the exits other than 130, printing each with its signals.
"""

from __future__ import annotations

import pathlib
import random
import signal
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
import test_sweep_signals as t  # noqa: E402  (the test's own helpers)


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 40
    fails = 0
    for k in range(n):
        rng = random.Random(k)
        cfg, data, p = t._start(pathlib.Path(tempfile.mkdtemp()), jobs=2)
        t._wait_for_manifest(data, p)
        time.sleep(rng.uniform(0.0, 0.6))
        count = rng.randint(2, 4)
        gaps = [rng.uniform(0.01, 0.15) for _ in range(count - 1)]
        sigs = [rng.choice([signal.SIGINT, signal.SIGTERM]) for _ in range(count)]
        out, err, _ = t._signal_and_finish(p, sigs, gaps)
        if p.returncode != 130:
            fails += 1
            print(f"attempt {k}: exit {p.returncode}, signals {[s.name for s in sigs]}, gaps {gaps}: "
                  f"{out.strip()[-120:]!r} {err.strip()[-200:]!r}", flush=True)
    print(f"{fails} of {n} attempts did not exit 130")


if __name__ == "__main__":
    main()
