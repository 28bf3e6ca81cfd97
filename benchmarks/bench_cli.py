"""Benchmark of the command line's start-up (not a test): ``python benchmarks/bench_cli.py [--repeats N]``.

Wall time of fresh processes, best of N (interpreter start included), as a user runs them:

* ``python -c "import musclepipe"`` (target <= 0.3 s);
* ``musclepipe --help`` (target <= 0.3 s);
* ``musclepipe run -m 4 -f 100 -T 2 -o FILE`` with numba's cache warm (target <= 0.6 s);

then where a ``run`` spends its time, in one fresh process (import of each heavy library, the
numerics layer with its numba cache load, the simulation, the Parquet write, and the
interpreter's exit with and without ``gc.freeze()``), and the
slowest imports of a ``run`` by ``python -X importtime`` (cumulative microseconds, the
top-level packages only).  Prints Markdown.  Timings on a shared machine vary; the load
average is printed with them.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PY = sys.executable
CLI = str(Path(PY).with_name("musclepipe"))
TARGETS = {"import musclepipe": 0.3, "musclepipe --help": 0.3, "musclepipe run (2-s Model 4)": 0.6}

_PHASES = """
import time
t = [time.perf_counter()]
import typer; t.append(time.perf_counter())
import numba; t.append(time.perf_counter())
import pandas; t.append(time.perf_counter())
import pyarrow.parquet; t.append(time.perf_counter())
from musclepipe.numerics.solve import simulate; t.append(time.perf_counter())
from musclepipe.pipeline.io import write_parquet; t.append(time.perf_counter())
df = simulate(4, 100, 0.0, 2.0); t.append(time.perf_counter())
df = simulate(4, 100, 0.0, 2.0); t.append(time.perf_counter())
write_parquet(df, {out!r}, {{}}); t.append(time.perf_counter())
print(' '.join(f'{{b - a:.4f}}' for a, b in zip(t, t[1:])))
"""
_PHASE_NAMES = ("import typer", "import numba", "import pandas", "import pyarrow.parquet",
                "import musclepipe.numerics.solve (rest, with the numba cache load of the kernel)",
                "import musclepipe.pipeline.io (rest)", "first simulate (Model 4, 100 Hz, 2 s)",
                "second simulate (same)", "write the Parquet file")


def exit_time(freeze: bool, repeats: int) -> float:
    """Seconds from a process's last output to its exit, with numba's kernel and pandas loaded,
    without or with ``gc.freeze()`` first (what ``musclepipe.cli.main.main`` does)."""
    code = ("import sys, gc\nfrom musclepipe.numerics.solve import simulate\nsimulate(4, 100, 0.0, 0.1)\n"
            + ("gc.freeze()\n" if freeze else "") + "print('done', flush=True)\n")
    best = float("inf")
    for _ in range(repeats):
        p = subprocess.Popen([PY, "-c", code], stdout=subprocess.PIPE, text=True)
        p.stdout.readline()
        t0 = time.perf_counter()
        p.wait()
        best = min(best, time.perf_counter() - t0)
    return best


def _wall(cmd: list[str], cwd: str) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def best_of(cmd: list[str], cwd: str, repeats: int) -> float:
    return min(_wall(cmd, cwd) for _ in range(repeats))


def top_imports(cmd: list[str], cwd: str, n: int = 15) -> list[tuple[str, int, int]]:
    """The ``n`` slowest imports of ``cmd`` by ``-X importtime``: (module, nesting depth,
    cumulative microseconds, which includes the modules it imports)."""
    r = subprocess.run([PY, "-X", "importtime", *cmd], cwd=cwd, capture_output=True, text=True, check=True)
    rows = []
    for line in r.stderr.splitlines():
        if not line.startswith("import time:") or line.count("|") != 2:
            continue
        _, cumulative, name = line[len("import time:"):].split("|")
        if cumulative.strip().isdigit():  # not the header line
            rows.append((name.strip(), (len(name) - len(name.lstrip()) - 1) // 2, int(cumulative)))
    return sorted(rows, key=lambda row: -row[2])[:n]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="fresh processes per command (best is kept)")
    args = ap.parse_args()
    work = tempfile.mkdtemp(prefix="bench_cli_")  # outside the checkout, as a user runs it
    try:
        out = os.path.join(work, "m4.parquet")
        run = [CLI, "run", "-m", "4", "-f", "100", "-T", "2", "-o", out]
        subprocess.run(run, cwd=work, check=True, capture_output=True)  # warms numba's cache
        # the floor of any numba command: a fresh interpreter that imports numba and calls a
        # one-line cache=True function (its machine code loaded from the cache, numba's CPU
        # target set up): what `run` cannot go below while its kernel is numba's
        with open(os.path.join(work, "nbfloor.py"), "w") as fh:
            fh.write("from numba import njit\n\n@njit(cache=True)\ndef f(x):\n    return x + 1.0\n")
        floor = [PY, "-c", "import nbfloor; nbfloor.f(1.0)"]
        subprocess.run(floor, cwd=work, check=True, capture_output=True)  # fills its cache
        rows = {
            "numba floor: import numba, one cached one-line function": best_of(floor, work, args.repeats),
            "import musclepipe": best_of([PY, "-c", "import musclepipe"], work, args.repeats),
            "musclepipe --help": best_of([CLI, "--help"], work, args.repeats),
            "musclepipe run (2-s Model 4)": best_of(run, work, args.repeats),
        }
        print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; best of {args.repeats} fresh processes\n")
        print("| command | wall s | target s |\n|---|---|---|")
        for k, v in rows.items():
            print(f"| {k} | {v:.3f} | {TARGETS.get(k, '-')} |")
        # what a `run` is made of, each piece alone in a fresh process (best of N): the floor
        # of a run whose kernel is numba's, with and without pandas
        pieces = {
            "interpreter (python -c pass)": "pass",
            "import numba": "import numba",
            "import musclepipe.numerics.lanes (numba + its CPU target + the eager dispatcher), no pandas":
                "import musclepipe.numerics.lanes",
            "import pandas, then a 2-s Model-4 simulate (the kernel loaded from the cache)":
                "import pandas; from musclepipe.numerics.solve import simulate; simulate(4, 100, 0.0, 2.0)",
            "import pandas": "import pandas",
            "import pyarrow.parquet (no pandas)": "import pyarrow.parquet",
            "import typer": "import typer",
        }
        alone = {k: best_of([PY, "-c", v], work, args.repeats) for k, v in pieces.items()}
        print("\n| one piece alone, fresh process | wall s |\n|---|---|")
        for k, v in alone.items():
            print(f"| {k} | {v:.3f} |")
        keys = list(alone)
        numerics = alone[keys[3]] - alone[keys[4]] + alone[keys[0]]  # the simulate process without its pandas
        print(f"| the numerics alone: the simulate process less import pandas | {numerics:.3f} |")
        print(f"| floor of a pandas-free run: that + pyarrow.parquet + typer (each less the interpreter) | "
              f"{numerics + alone[keys[5]] + alone[keys[6]] - 2 * alone[keys[0]]:.3f} |")
        phases = subprocess.run([PY, "-c", _PHASES.format(out=out)], cwd=work, capture_output=True, text=True,
                                check=True).stdout.split()
        print("\n| inside one `run`-like process | s |\n|---|---|")
        for name, s in zip(_PHASE_NAMES, phases):
            print(f"| {name} | {float(s):.3f} |")
        print(f"| interpreter exit after a run, without gc.freeze() | {exit_time(False, args.repeats):.3f} |")
        print(f"| interpreter exit after a run, with gc.freeze() (as `musclepipe` does) | {exit_time(True, args.repeats):.3f} |")
        print("\n| `python -X importtime` of `musclepipe run`: slowest imports | depth | cumulative ms |\n|---|---|---|")
        for name, depth, us in top_imports(["-m", "musclepipe.cli.main", *run[1:]], work):
            print(f"| {name} | {depth} | {us / 1000:.1f} |")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
