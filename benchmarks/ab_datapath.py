"""A/B of the data path of two git revisions (not a test):
``python benchmarks/ab_datapath.py REV_A REV_B [--pairs 4] [--config configs/model4-10k.toml]``.

Each revision's tree is exported (``git archive``) into a temporary directory, its bytecode and
its Model-4 kernel compiled there (its own numba cache); then ``musclepipe sweep CONFIG --jobs 2``
and ``musclepipe analyze`` run from each in turn, A-B then B-A, so that a slow spell of the shared
machine hits both alike.  Prints each command's wall time per revision and the median ratio of
sweep + analyze, B / A, over the pairs.
"""

from __future__ import annotations

import argparse
import compileall
import io
import os
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def export(rev: str, into: Path) -> Path:
    data = subprocess.run(["git", "-C", str(ROOT), "archive", rev], capture_output=True, check=True).stdout
    tarfile.open(fileobj=io.BytesIO(data)).extractall(into, filter="data")
    compileall.compile_dir(str(into / "musclepipe"), quiet=1)
    env = dict(os.environ, PYTHONPATH=str(into))
    subprocess.run([sys.executable, "-c", "from musclepipe.pipeline.execute import warm_up; warm_up([4])"],
                   env=env, check=True, cwd=into)
    return into


def timed(tree: Path, *args) -> float:
    env = dict(os.environ, PYTHONPATH=str(tree))
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "musclepipe.cli.main", *map(str, args)], env=env, cwd=tree,
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{tree.name}: {' '.join(map(str, args))} failed:\n{r.stderr}")
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("rev_a")
    ap.add_argument("rev_b")
    ap.add_argument("--pairs", type=int, default=4)
    ap.add_argument("--config", default="configs/model4-10k.toml")
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="ab-datapath-"))
    try:
        trees = {"A": export(args.rev_a, root / "A"), "B": export(args.rev_b, root / "B")}
        print(f"A = {args.rev_a}, B = {args.rev_b}; load average at start {os.getloadavg()[0]:.2f}\n")
        print("| pair | side | sweep, s | analyze, s |\n|---|---|---|---|")
        totals: dict[str, list[float]] = {"A": [], "B": []}
        for i in range(args.pairs):
            for side in ("AB" if i % 2 == 0 else "BA"):
                tree, data = trees[side], root / f"data-{side}"
                shutil.rmtree(data, ignore_errors=True)
                s = timed(tree, "sweep", args.config, "--data", data, "--jobs", "2")
                a = timed(tree, "analyze", "--data", data)
                totals[side].append(s + a)
                print(f"| {i + 1} | {side} | {s:.2f} | {a:.2f} |")
        ratios = [b / a for a, b in zip(totals["A"], totals["B"])]
        print(f"\nsweep + analyze, B / A per pair: {', '.join(f'{r:.3f}' for r in ratios)}; "
              f"median {statistics.median(ratios):.3f}; load average at end {os.getloadavg()[0]:.2f}")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
