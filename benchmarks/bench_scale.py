"""How a summaries-only sweep grows with its grid: time per run, peak memory, bytes per run.

    python benchmarks/bench_scale.py                 # 10k, 40k, 100k, 320k, 1M runs
    python benchmarks/bench_scale.py --sizes 10000 40000 --duration 2.0
    python benchmarks/bench_scale.py --huge          # and 10M (hours on 2 cores)
    python benchmarks/bench_scale.py --code DIR      # another checkout's musclepipe (a baseline)

Each size is one ``musclepipe sweep`` of Model 4 (5 frequencies x 10 SE stiffnesses x n/50
loads, ``duration`` s each, ``traces = false``, ``--jobs 2``) into a fresh data directory, in its
own process.  Measured: wall time (and per run), the driver's peak RSS (its VmHWM, written at
exit), the workers' peak RSS (the largest VmHWM among the driver's children, sampled every
0.2 s), the bytes per run of DIR/summary and of the sweep record (DIR/sweeps), and the driver's
CPU time.  The load average is printed before and after: the machine may be shared.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CONFIG = """
[sweep]
name = "scale{n}"
models = 4
frequencies = [20, 40, 60, 80, 100]
loads = {{start = 0.0, stop = {stop}, step = 0.01}}
duration = {duration}
[sweep.set]
se_stiffness = [1500, 1600, 1700, 1800, 1900, 2000, 2100, 2200, 2300, 2400]
[sweep.output]
traces = false
"""

#: the driver: the CLI, with its own peak RSS and CPU time written at exit
CHILD = ("import atexit, json, os, re, resource, sys; from musclepipe.cli.main import main\n"
         "def _peak():\n"
         "    hwm = re.search(r'VmHWM:\\s+(\\d+) kB', open('/proc/self/status').read()).group(1)\n"
         "    ru = resource.getrusage(resource.RUSAGE_SELF)\n"
         "    open(os.environ['BENCH_PEAK'], 'w').write(json.dumps({'kb': int(hwm), 'cpu': ru.ru_utime + ru.ru_stime}))\n"
         "atexit.register(_peak)\n"
         "sys.argv = ['musclepipe', *sys.argv[1:]]; main()\n")


def _hwm_kb(pid: int) -> int:
    try:
        return int(re.search(r"VmHWM:\s+(\d+) kB", Path(f"/proc/{pid}/status").read_text()).group(1))
    except (OSError, AttributeError):
        return 0


def _children(pid: int) -> list[int]:
    out = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            out += [int(x) for x in Path(f"/proc/{pid}/task/{task}/children").read_text().split()]
    except OSError:
        pass
    return out


def load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def one(n: int, duration: float, tmp: Path, code: Path | None, jobs: int) -> dict:
    if n % 50:
        raise SystemExit(f"--sizes: {n} is not a multiple of 50 (5 frequencies x 10 stiffnesses)")
    cfg = tmp / f"scale{n}.toml"
    cfg.write_text(CONFIG.format(n=n, stop=round(n // 50 * 0.01, 2), duration=duration))
    data = tmp / f"data{n}"
    peak = tmp / f"peak{n}.json"
    env = dict(os.environ, BENCH_PEAK=str(peak))
    if code is not None:
        env["PYTHONPATH"] = str(code)
    cmd = [sys.executable, "-c", CHILD, "sweep", str(cfg), "--data", str(data), "--jobs", str(jobs),
           "--max-runs", str(n)]
    workers = [0]
    t0 = time.perf_counter()
    # cwd: not this checkout, whose folder would come first on sys.path (python -c)
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp)

    def watch():
        while p.poll() is None:
            for c in _children(p.pid):
                workers[0] = max(workers[0], _hwm_kb(c))
            time.sleep(0.2)

    w = threading.Thread(target=watch, daemon=True)
    w.start()
    out, err = p.communicate()
    wall = time.perf_counter() - t0
    w.join()
    if p.returncode != 0:
        raise SystemExit(f"sweep of {n} runs failed ({p.returncode}): {err[-2000:]}")
    rec = json.loads(peak.read_text())
    size = lambda sub: sum(f.stat().st_size for f in (data / sub).rglob("*") if f.is_file())  # noqa: E731
    m = re.search(r"(\d+) computed", out)
    assert m and int(m[1]) == n, out
    return {"runs": n, "wall_s": wall, "us_per_run": wall / n * 1e6, "driver_peak_MB": rec["kb"] / 1024,
            "driver_cpu_s": rec["cpu"], "workers_peak_MB": workers[0] / 1024,
            "summary_B_per_run": size("summary") / n, "record_B_per_run": size("sweeps") / n,
            "summary_files": len(list((data / "summary").glob("*.parquet")))}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[10_000, 40_000, 100_000, 320_000, 1_000_000])
    ap.add_argument("--huge", action="store_true", help="also 10,000,000 runs")
    ap.add_argument("--duration", type=float, default=0.5, help="seconds simulated per run (default 0.5)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--code", type=Path, help="run another checkout's musclepipe (its repository root)")
    ap.add_argument("--keep", type=Path, help="keep the data directories here")
    a = ap.parse_args(argv)
    sizes = a.sizes + ([10_000_000] if a.huge else [])
    print(f"# bench_scale: Model 4, {a.duration:g} s runs, summaries only, --jobs {a.jobs}; "
          f"code {a.code or ROOT}; load average at start {load()}", flush=True)
    rows = []
    with tempfile.TemporaryDirectory(dir=a.keep) as tmp:
        for n in sizes:
            r = one(n, a.duration, Path(tmp), a.code, a.jobs)
            r["load"] = load()
            rows.append(r)
            print(json.dumps({k: round(v, 2) if isinstance(v, float) else v for k, v in r.items()}), flush=True)
            import shutil

            shutil.rmtree(Path(tmp) / f"data{n}", ignore_errors=True)
    print()
    print("| runs | wall | per run | driver peak RSS | driver CPU | workers' peak RSS | summaries | record | load after |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['runs']:,} | {r['wall_s']:.1f} s | {r['us_per_run']:.0f} us | {r['driver_peak_MB']:.0f} MB | "
              f"{r['driver_cpu_s']:.1f} s | {r['workers_peak_MB']:.0f} MB | {r['summary_B_per_run']:.0f} B/run "
              f"({r['summary_files']} files) | {r['record_B_per_run']:.1f} B/run | {r['load']} |")
    if len(rows) > 1:
        a0, b0 = rows[0], rows[-1]
        slope = (b0["driver_peak_MB"] - a0["driver_peak_MB"]) * 2**20 / (b0["runs"] - a0["runs"])
        print(f"\ndriver peak RSS growth {a0['runs']:,} -> {b0['runs']:,} runs: {slope:.1f} B/run; "
              f"time per run {b0['us_per_run'] / a0['us_per_run']:.2f}x; load average at end {load()}")


if __name__ == "__main__":
    main()
