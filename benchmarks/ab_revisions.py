"""A/B benchmark of two git revisions of the package (not a test), in one process:
`python benchmarks/ab_revisions.py REV_A REV_B [--columns a,b,...] [--model 4] [--rounds 12] [--single]`.

Each revision's ``musclepipe/`` is exported (``git archive``) into a temporary directory under
another name (mpA, mpB; its absolute imports renamed to match) and imported beside the other,
each with its own numba cache there.  The 96-load batch (100 Hz, 2 s; with ``--single``, one
``simulate`` at 5 N, ten calls a round) then runs through both, alternating A-B and B-A, so that a
slow spell of the machine hits both alike.  Prints best and median simulated s per wall s and
the ratios B/A.  ``--columns`` is a comma-separated list ("" for none, "all" for all; default the two the
saturation and ending points need).
"""

from __future__ import annotations

import argparse
import importlib
import io
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def export(rev: str, name: str, into: Path) -> None:
    data = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "musclepipe"], capture_output=True,
                          check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(into, filter="data")
    (into / "musclepipe").rename(into / name)
    for path in (into / name).rglob("*.py"):  # the package imports itself by its absolute name
        text = path.read_text()
        for old in ("from musclepipe", "import musclepipe", '"musclepipe.'):
            text = text.replace(old, old.replace("musclepipe", name))
        path.write_text(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev_a")
    ap.add_argument("rev_b")
    ap.add_argument("--columns", default="se_force_N,ce_length_mm")
    ap.add_argument("--model", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--single", action="store_true", help="time simulate (one run) instead of the batch")
    args = ap.parse_args()
    cols = None if args.columns == "all" else tuple(c for c in args.columns.split(",") if c)
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["NUMBA_CACHE_DIR"] = str(Path(tmp) / "numba")
        for rev, name in ((args.rev_a, "mpA"), (args.rev_b, "mpB")):
            export(rev, name, Path(tmp))
        sys.path.insert(0, tmp)
        pkgs = {"A": importlib.import_module("mpA"), "B": importlib.import_module("mpB")}
        for mp in pkgs.values():  # compile
            mp.simulate_batch(args.model, [mp.RunSpec(100, 1.0), mp.RunSpec(100, 2.0)], 0.01, columns=cols)
        times: dict[str, list[float]] = {"A": [], "B": []}
        for r in range(args.rounds):
            for name in ("A", "B") if r % 2 == 0 else ("B", "A"):
                mp = pkgs[name]
                specs = [mp.RunSpec(100, x) for x in np.linspace(0.0, 10.0, 96)]
                for _ in range(10 if args.single else 1):
                    t0 = time.perf_counter()
                    if args.single:
                        res = mp.simulate(args.model, 100, 5.0, 2.0, columns=cols)
                    else:
                        res = mp.simulate_batch(args.model, specs, 2.0, columns=cols)
                    times[name].append(time.perf_counter() - t0)
                    del res
    sim_s = 2.0 if args.single else 96 * 2.0
    for name, rev in (("A", args.rev_a), ("B", args.rev_b)):
        t = np.array(times[name])
        print(f"{name} ({rev}): best {sim_s / t.min():,.0f}  median {sim_s / np.median(t):,.0f} simulated s per wall s")
    print(f"B/A: best {min(times['A']) / min(times['B']):.3f}  median "
          f"{np.median(times['A']) / np.median(times['B']):.3f}  ({'all' if cols is None else len(cols)} columns, model {args.model})")


if __name__ == "__main__":
    main()
