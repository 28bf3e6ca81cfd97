"""Where a sweep's wall time goes (not a test): ``python benchmarks/timeline_sweep.py [--repeats 3]
[--config configs/model4-10k.toml]``.

Runs ``musclepipe sweep CONFIG --data D --jobs 2`` into an empty D in this interpreter (the
command's own code, with marks around the survey, the kernels' warm-up and the sweep loop, and in
each worker around its chunks), ``--repeats`` times, and prints per repeat the seconds from the
start of the process: the command parsed, the survey, the warm-up, the first chunk a worker
starts, the gap between the two workers' last chunks, the end of the loop; and the CPU seconds
of the driver and of the workers.  The serial part is what runs before the first chunk starts.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import os, sys, time
T0 = float(sys.argv[1]); LOG = sys.argv[2]
def mark(what):
    with open(LOG, "a") as f:
        f.write(f"{time.time() - T0:.4f} {os.getpid()} {what}\n")
from musclepipe.cli.main import app
from musclepipe.cli import main as M, options
from musclepipe.pipeline import execute
mark("cli imported")
def wrap(name):
    f = getattr(execute, name)
    def g(*a, **k):
        mark(name + " begin")
        try:
            return f(*a, **k)
        finally:
            mark(name + " end")
    setattr(execute, name, g)
for name in ("survey", "warm_up", "_drive"):
    wrap(name)
chunk = execute.run_chunk
def run_chunk(c):
    mark("chunk begin")
    try:
        return chunk(c)
    finally:
        mark("chunk end")
execute.run_chunk = run_chunk
import resource
exit_now = options._exit_now
def at_exit(code):  # the sweep ends at once (options.end_at_once), without atexit handlers
    r = resource.getrusage(resource.RUSAGE_SELF)
    mark(f"cpu {r.ru_utime + r.ru_stime:.3f}")
    mark("exit")
    exit_now(code)
options._exit_now = at_exit
sys.argv = ["musclepipe", *sys.argv[3:]]
M.main()  # as the console script: its exit too
"""


def one(config: str) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "marks.txt"
        log.touch()
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.time()
        subprocess.run([sys.executable, "-c", CHILD, repr(t0), str(log), "sweep", config, "--data",
                        str(Path(tmp) / "d"), "--jobs", "2"], check=True, capture_output=True, cwd=ROOT)
        wall = time.time() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        marks = [line.split(" ", 2) for line in log.read_text().splitlines()]
    driver = marks[0][1]  # the first mark is the driver's
    at = {what: float(t) for t, pid, what in marks if pid == driver}
    ends: dict[str, float] = {}
    starts: dict[str, float] = {}
    for t, pid, what in marks:
        if what == "chunk begin":
            starts.setdefault(pid, float(t))
        elif what == "chunk end":
            ends[pid] = float(t)
    cpu_all = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    cpu_driver = next(float(w.split()[1]) for _, pid, w in marks if pid == driver and w.startswith("cpu "))
    last = sorted(ends.values())
    return {
        "cli imported": at["cli imported"], "survey": (at["survey begin"], at["survey end"]),
        "warm-up": (at["warm_up begin"], at["warm_up end"]), "first chunk": min(starts.values()),
        "last chunks end": (last[0], last[-1]), "loop end": at["_drive end"], "exit": at["exit"], "process end": wall,
        "cpu driver": cpu_driver, "cpu workers": cpu_all - cpu_driver,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--config", default="configs/model4-10k.toml")
    args = ap.parse_args()
    print(f"cores: {os.cpu_count()}, load average at start: {os.getloadavg()[0]:.2f}\n")
    print("| repeat | CLI and pipeline imported | survey | warm-up | first chunk | workers' last chunks end (gap) "
          "| loop end | exit | process end | CPU driver / workers |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for i in range(args.repeats):
        r = one(args.config)
        a, b = r["last chunks end"]
        print(f"| {i + 1} | {r['cli imported']:.3f} | {r['survey'][0]:.3f}-{r['survey'][1]:.3f} "
              f"| {r['warm-up'][0]:.3f}-{r['warm-up'][1]:.3f} | {r['first chunk']:.3f} | {a:.3f}, {b:.3f} "
              f"({b - a:.3f}) | {r['loop end']:.3f} | {r['exit']:.3f} | {r['process end']:.3f} | {r['cpu driver']:.2f} / "
              f"{r['cpu workers']:.2f} |")
    print(f"\nseconds from the process's start; load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
