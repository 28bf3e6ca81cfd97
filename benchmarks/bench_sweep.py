"""Benchmark of sweeps (not a test): ``python benchmarks/bench_sweep.py [--repeats N] [--root DIR]``.

End to end, as a user runs them (``musclepipe sweep ...`` in a subprocess, interpreter start
included), after the numba kernels are compiled (the cache is warmed first):

* configs/thesis.toml (every run of chapter 5) into a fresh data directory;
* configs/model4-1000.toml (1,000 Model-4 runs of 2 s) into a fresh data directory, and again
  with everything cached (a re-run);
* the same 1,000 runs on ``--dask-local 2`` (cluster start included);
* overhead per run outside the kernel: the same 1,000 runs in one process, once through
  ``simulate_batch`` alone (the core's batch entry point: kernel + its DataFrame) and once as a
  serial sweep; the difference, split into table + Parquet write and the rest;
* bytes per 2-s run (full resolution, float32, every 10th sample).

Prints Markdown.  Timings on a shared machine vary; the load average is printed with them.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "musclepipe.cli.main"]


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_cli(*args) -> tuple[float, float, str]:
    """(wall s, CPU s of the command and its workers, stdout)."""
    c0, t0 = _children_cpu(), time.perf_counter()
    r = subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, args))} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    return wall, cpu, r.stdout.strip()


def timed_sweep(root: Path, config: str, repeats: int, *extra) -> dict:
    walls, cpus, out = [], [], ""
    for i in range(repeats):
        data = root / f"bench-{Path(config).stem}-{i}"
        shutil.rmtree(data, ignore_errors=True)
        w, c, out = run_cli("sweep", ROOT / config, "--data", data, *extra)
        walls.append(w)
        cpus.append(c)
        if i < repeats - 1:
            shutil.rmtree(data, ignore_errors=True)
    return {"walls": walls, "cpus": cpus, "out": out, "data": data}


def fmt(ws) -> str:
    return f"{min(ws):.2f} s (median {statistics.median(ws):.2f}, {len(ws)} runs)" if len(ws) > 1 else f"{ws[0]:.2f} s"


def overhead(root: Path) -> dict:
    from musclepipe.numerics.solve import RunSpec, simulate_batch
    from musclepipe.pipeline import expand, load_config, run_sweep
    from musclepipe.pipeline.execute import _end, _phase, plan_chunks, warm_up

    cfg = load_config(ROOT / "configs" / "model4-1000.toml")
    runs = expand(cfg)
    warm_up({4})
    chunks = plan_chunks(runs, str(root), False, {}, workers=2)
    t0 = time.perf_counter()
    for c in chunks:
        r0 = c.first
        res = simulate_batch(r0.model, [RunSpec(r.frequency, r.load, dict(r.overrides)) for r in c.runs], r0.duration,
                             twitch=r0.twitch, end=_end(r0.end), reflex_phase=_phase(r0.reflex_phase),
                             substeps=r0.substeps)
        del res
    kernel = (time.perf_counter() - t0) / len(runs)
    data = root / "bench-serial"
    shutil.rmtree(data, ignore_errors=True)
    t0 = time.perf_counter()
    s = run_sweep(cfg, runs, data, jobs=1)
    total = (time.perf_counter() - t0) / len(runs)
    assert s.computed == len(runs), s
    sizes = [p.stat().st_size for p in (data / "runs").rglob("*.parquet")]
    shutil.rmtree(data, ignore_errors=True)
    return {"kernel": kernel, "total": total, "write": s.write_s / s.computed, "sim_in_sweep": s.simulate_s / s.computed,
            "sizes": sizes}


def bytes_variants(root: Path) -> dict:
    out = {}
    for label, extra in (("float64, every sample (default)", []),
                         ("float32", ["+output.precision=float32"]),
                         ("float64, every 10th sample (1e-3 s)", ["+output.every=10"]),
                         ("float32, every 10th sample", ["+output.precision=float32", "+output.every=10"])):
        data = root / "bench-bytes"
        shutil.rmtree(data, ignore_errors=True)
        run_cli("sweep", ROOT / "configs" / "model4-1000.toml", "frequencies=20,60,100", "loads=range(0,20,2)",
                *extra, "--data", data)
        sizes = [p.stat().st_size for p in (data / "runs").rglob("*.parquet")]
        out[label] = statistics.mean(sizes)
        shutil.rmtree(data, ignore_errors=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--root", type=Path, default=None, help="where the data directories go (default: a temp dir)")
    ap.add_argument("--no-dask", action="store_true")
    args = ap.parse_args()
    root = args.root or Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    root.mkdir(parents=True, exist_ok=True)
    print(f"cores: {os.cpu_count()}, load average at start: {os.getloadavg()[0]:.2f}, data under {root}\n")

    t0 = time.perf_counter()
    subprocess.run([*sys.executable.split(), "-c", "from musclepipe.pipeline.execute import warm_up; warm_up(range(1, 10))"],
                   check=True)
    warm = time.perf_counter() - t0

    thesis = timed_sweep(root, "configs/thesis.toml", args.repeats)
    shutil.rmtree(thesis["data"], ignore_errors=True)
    big = timed_sweep(root, "configs/model4-1000.toml", args.repeats)
    w_cached, _, out_cached = run_cli("sweep", ROOT / "configs" / "model4-1000.toml", "--data", big["data"])
    shutil.rmtree(big["data"], ignore_errors=True)
    dask = None if args.no_dask else timed_sweep(root, "configs/model4-1000.toml", 1, "--dask-local", "2")
    if dask:
        shutil.rmtree(dask["data"], ignore_errors=True)
    ov = overhead(root)
    sizes = bytes_variants(root)
    load_end = os.getloadavg()[0]

    n = 1000
    print("| measurement | value |")
    print("|---|---|")
    print(f"| warm numba cache, load the 9 model kernels (one process) | {warm:.2f} s |")
    print(f"| `musclepipe sweep configs/thesis.toml` (184 runs), wall | {fmt(thesis['walls'])} |")
    print(f"| `musclepipe sweep configs/model4-1000.toml` (1,000 x 2 s), wall | {fmt(big['walls'])} |")
    print(f"| same, CPU time of the command and its 2 workers | {min(big['cpus']):.2f} s ({min(big['cpus']) / n * 1e3:.1f} ms a run) |")
    print(f"| same, re-run with everything cached | {w_cached:.2f} s |")
    if dask:
        print(f"| same, `--dask-local 2` (cluster start included) | {fmt(dask['walls'])} |")
    print(f"| one process: `simulate_batch` alone (kernel + DataFrame), per run | {ov['kernel'] * 1e3:.2f} ms |")
    print(f"| one process: serial sweep, per run | {ov['total'] * 1e3:.2f} ms |")
    print(f"| overhead per run outside the kernel | {(ov['total'] - ov['kernel']) * 1e3:.2f} ms "
          f"(table + Parquet write + rename {ov['write'] * 1e3:.2f} ms, rest {(ov['total'] - ov['sim_in_sweep'] - ov['write']) * 1e3:.2f} ms) |")
    print(f"| bytes per 2-s Model-4 run (20,001 rows x 22 columns), mean of 1,000 | "
          f"{statistics.mean(ov['sizes']) / 1e6:.2f} MB (min {min(ov['sizes']) / 1e6:.2f}, max {max(ov['sizes']) / 1e6:.2f}) |")
    for label, b in sizes.items():
        print(f"| bytes per 2-s run, {label} (30 runs) | {b / 1e6:.3f} MB |")
    print(f"\nload average at end: {load_end:.2f}")
    print(f"\nlast outputs:\n    {thesis['out']}\n    {big['out']}\n    {out_cached}")
    if dask:
        print(f"    {dask['out']}")
    if args.root is None:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
