"""Benchmark of the data path (not a test): ``python benchmarks/bench_datapath.py [--repeats N] [--big]``.

Measured in one run, on the same 10,000 runs (configs/model4-10k.toml: Model 4, 5 frequencies x
2,000 loads, 2 s each, summaries only), after the numba kernels and the package's bytecode are
compiled:

* ``simulate_batch`` alone, one core, in this process (96 runs a call, results dropped), with
  the two columns the saturation/ending points need and with the summary's nine columns;
  ``summarize_batch`` (the summaries-only sweep's numerics: kernel + rows, no frames), and the
  rows made as before it, through frames (``simulate_batch`` + ``summary_row``);
* ``musclepipe sweep configs/model4-10k.toml --data D --jobs 2`` then ``musclepipe analyze --data D``
  (subprocesses, interpreter start included): end to end, against ``simulate_batch`` alone; the
  same with ``output.energy=false`` (no energy residual: its terms not integrated);
* ``analyze`` of the 10,000 summaries in this process; bytes of summaries per run;
* expanding the 100,000 runs of configs/model4-100k.toml; with ``--big``, that sweep end to end;
* traces, one file per run against one file per chunk (16 runs), on 160 runs with the trace
  options ``every = 10``, 2 float32 columns, and with full traces: bytes, files, write time and
  the time to load one run's trace.

Prints Markdown.  The machine is shared: repeats give ranges (min - max).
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

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "musclepipe.cli.main"]


def _children_cpu() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


CPU: list[float] = []  # CPU s of each run_cli command and its workers


def run_cli(*args) -> tuple[float, str]:
    c0, t0 = _children_cpu(), time.perf_counter()
    r = subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    CPU.append(_children_cpu() - c0)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, args))} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    return wall, r.stdout.strip()


def rng(xs, unit="s", digits=2) -> str:
    """min - max over the repeats, and their median (a shared machine's speed drifts
    within a run: the median of a ratio taken in each repeat is the steadier figure)."""
    import statistics

    lo, hi = min(xs), max(xs)
    if len(xs) == 1:
        return f"{lo:.{digits}f} {unit}"
    return f"{lo:.{digits}f} - {hi:.{digits}f} {unit} ({len(xs)} runs, median {statistics.median(xs):.{digits}f})"


def simulate_batch_alone(runs, columns, per_call: int = 96) -> float:
    from musclepipe.numerics.solve import RunSpec, simulate_batch

    r0 = runs[0]
    c0, t0 = time.process_time(), time.perf_counter()
    for i in range(0, len(runs), per_call):
        part = runs[i:i + per_call]
        res = simulate_batch(r0.model, [RunSpec(r.frequency, r.load, dict(r.overrides)) for r in part], r0.duration,
                             substeps=r0.substeps, columns=columns)
        del res
    SB_CPU.append(time.process_time() - c0)
    return time.perf_counter() - t0


SB_CPU: list[float] = []  # CPU s of each simulate_batch_alone


def frames_path_alone(runs, columns, per_call: int = 96) -> float:
    """The summary rows as the sweep made them before summarize_batch: simulate_batch with the
    summary's columns, then summary_row of each frame; CPU s."""
    from musclepipe.numerics.solve import RunSpec, simulate_batch
    from musclepipe.pipeline.summaries import summary_row

    r0 = runs[0]
    c0 = time.process_time()
    for i in range(0, len(runs), per_call):
        part = runs[i:i + per_call]
        res = simulate_batch(r0.model, [RunSpec(r.frequency, r.load, dict(r.overrides)) for r in part], r0.duration,
                             substeps=r0.substeps, columns=columns)
        rows = [summary_row(b.frame, r.run_id) for r, b in zip(part, res)]
        del res, rows
    return time.process_time() - c0


def summarize_batch_alone(runs, per_call: int = 2000) -> tuple[float, float]:
    """The summaries-only sweep's numerics in this process: summarize_batch (kernel + rows, no
    frames) on the runs, per_call at a time (the sweep's chunk size); (wall, CPU) s."""
    from musclepipe.numerics.batch_summary import summarize_batch
    from musclepipe.numerics.solve import RunSpec

    r0 = runs[0]
    c0, t0 = time.process_time(), time.perf_counter()
    for i in range(0, len(runs), per_call):
        part = runs[i:i + per_call]
        res = summarize_batch(r0.model, [RunSpec(r.frequency, r.load, dict(r.overrides)) for r in part],
                              r0.duration, substeps=r0.substeps)
        assert all(b.row is not None for b in res)
        del res
    return time.perf_counter() - t0, time.process_time() - c0


def traces_layout(root: Path) -> dict:
    """One file per run against one per chunk of 16 runs, for 160 Model-4 runs of 2 s."""
    import pyarrow as pa
    import pyarrow.dataset as ds
    import pyarrow.parquet as pq

    from musclepipe.numerics.solve import RunSpec, simulate_batch
    from musclepipe.pipeline import config_from_dict, expand
    from musclepipe.pipeline.io import write_parquet
    from musclepipe.pipeline.store import run_table

    out = {}
    for label, output in (("every 10th sample, se_force_N + ce_length_mm, float32",
                           {"every": 10, "precision": "float32", "columns": ["se_force_N", "ce_length_mm"]}),
                          ("full traces (every sample, all columns, float64)", {})):
        cfg = config_from_dict({"sweep": {"name": "layout", "models": 4, "frequencies": [20, 60, 100],
                                          "loads": {"start": 0.0, "stop": 16.0, "step": 0.3}, "duration": 2.0,
                                          "output": output}})
        runs = expand(cfg)[:160]
        frames = {}
        for i in range(0, len(runs), 16):
            part = runs[i:i + 16]
            cols = runs[0].output.columns
            res = simulate_batch(4, [RunSpec(r.frequency, r.load) for r in part], 2.0,
                                 columns=None if cols is None else [c for c in cols if c != "time_s"])
            for r, b in zip(part, res):
                b.frame.attrs = {}
                frames[r.run_id] = (r, run_table(b.frame, r))
        row = {}
        for layout in ("per run", "per chunk"):
            d = root / f"layout-{layout.replace(' ', '-')}"
            shutil.rmtree(d, ignore_errors=True)
            items = list(frames.values())
            t0 = time.perf_counter()
            if layout == "per run":
                for r, t in items:
                    write_parquet(t, d / r.relpath, {"run_id": r.run_id})
            else:
                for i in range(0, len(items), 16):
                    part = items[i:i + 16]
                    write_parquet(pa.concat_tables([t for _, t in part]), d / f"chunk{i // 16}.parquet",
                                  {"run_ids": [r.run_id for r, _ in part]})
            write_s = time.perf_counter() - t0
            files = [p for p in d.rglob("*.parquet")]
            target = items[77][0]
            loads = []
            for _ in range(5):
                t0 = time.perf_counter()
                if layout == "per run":
                    df = pq.read_table(d / target.relpath).to_pandas()
                else:  # which chunk holds it is not known without an index: a filtered dataset read
                    df = ds.dataset(d).to_table(filter=ds.field("run_id") == target.run_id).to_pandas()
                loads.append(time.perf_counter() - t0)
            assert len(df) == frames[target.run_id][1].num_rows
            row[layout] = {"bytes": sum(p.stat().st_size for p in files), "files": len(files), "write_s": write_s,
                           "load_s": min(loads)}
            shutil.rmtree(d, ignore_errors=True)
        out[label] = row
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--big", action="store_true", help="also the 100,000-run sweep (~1 min)")
    ap.add_argument("--root", type=Path, default=None)
    ap.add_argument("--no-layout", action="store_true", help="skip the trace layout comparison")
    args = ap.parse_args()
    root = args.root or Path(tempfile.mkdtemp(prefix="bench-datapath-"))
    root.mkdir(parents=True, exist_ok=True)
    print(f"cores: {os.cpu_count()}, load average at start: {os.getloadavg()[0]:.2f}\n")

    from musclepipe.analysis.points import analyze
    from musclepipe.pipeline import expand, load_config
    from musclepipe.pipeline.execute import warm_up
    from musclepipe.pipeline.summaries import kernel_columns, summary_files

    # the package's bytecode as `make setup` (and a wheel's install) writes it: where
    # PYTHONDONTWRITEBYTECODE is set, an edited module is compiled again by every command
    import compileall

    compileall.compile_dir(str(ROOT / "musclepipe"), quiet=1)
    warm_up({4})
    subprocess.run([sys.executable, "-c", "from musclepipe.pipeline.execute import warm_up; warm_up([4])"], check=True)
    t0 = time.perf_counter()
    cfg = load_config(ROOT / "configs" / "model4-10k.toml")
    runs = expand(cfg)
    expand_10k = time.perf_counter() - t0
    n = len(runs)
    t0 = time.perf_counter()
    big = expand(load_config(ROOT / "configs" / "model4-100k.toml"))
    expand_100k = time.perf_counter() - t0
    n_big = len(big)
    del big
    summary_cols = [c for c in kernel_columns(4, None, False)]
    sb2, sb9, sweeps, analyzes, e2e, analyze_in, per_run = [], [], [], [], [], [], []
    e2e_cpu, sb2_cpu, sb9_cpu, sum_b, sum_b_cpu, old_cpu = [], [], [], [], [], []
    e2e_ne = []  # end to end with output.energy=false
    out_sweep = ""
    for i in range(args.repeats):
        sb2.append(simulate_batch_alone(runs, ["se_force_N", "ce_length_mm"]))
        sb9.append(simulate_batch_alone(runs, summary_cols))
        old_cpu.append(frames_path_alone(runs, summary_cols))
        w, c = summarize_batch_alone(runs)
        sum_b.append(w)
        sum_b_cpu.append(c)
        d = root / f"d{i}"
        shutil.rmtree(d, ignore_errors=True)
        w_s, out_sweep = run_cli("sweep", ROOT / "configs" / "model4-10k.toml", "--data", d, "--jobs", "2")
        w_a, _ = run_cli("analyze", "--data", d)
        e2e_cpu.append(CPU[-1] + CPU[-2])
        sb2_cpu.append(SB_CPU[-2])
        sb9_cpu.append(SB_CPU[-1])
        sweeps.append(w_s)
        analyzes.append(w_a)
        e2e.append(w_s + w_a)
        t0 = time.perf_counter()
        points = analyze(d)
        analyze_in.append(time.perf_counter() - t0)
        assert len(points) == n
        files = summary_files(d)
        per_run.append(sum(p.stat().st_size for p in files) / n)
        n_files = len(files)
        shutil.rmtree(d, ignore_errors=True)
        w_s, _ = run_cli("sweep", ROOT / "configs" / "model4-10k.toml", "--data", d, "--jobs", "2", "output.energy=false")
        w_a, _ = run_cli("analyze", "--data", d)
        e2e_ne.append(w_s + w_a)
        shutil.rmtree(d, ignore_errors=True)
    big_wall = []
    if args.big:
        d = root / "big"
        shutil.rmtree(d, ignore_errors=True)
        w, out_big = run_cli("sweep", ROOT / "configs" / "model4-100k.toml", "--data", d, "--jobs", "2")
        big_wall.append(w)
        sb_big = sb2[-1] * n_big / n  # simulate_batch 2 columns, one core, scaled to the big sweep
        big_bytes = sum(p.stat().st_size for p in summary_files(d)) / n_big
        shutil.rmtree(d, ignore_errors=True)
    layout = {} if args.no_layout else traces_layout(root)
    load_end = os.getloadavg()[0]

    print("| measurement (configs/model4-10k.toml: 10,000 Model-4 runs of 2 s) | value |")
    print("|---|---|")
    print(f"| `simulate_batch` alone, one core, 2 columns (se_force_N, ce_length_mm) | {rng(sb2)} |")
    print(f"| `simulate_batch` alone, one core, the summary's {len(summary_cols)} columns | {rng(sb9)} |")
    print(f"| `musclepipe sweep configs/model4-10k.toml --jobs 2` (summaries only), wall | {rng(sweeps)} |")
    print(f"| `musclepipe analyze` (command, interpreter start included), wall | {rng(analyzes)} |")
    print(f"| `summarize_batch` alone (kernel + summary rows, no frames), one core, wall / CPU | "
          f"{rng(sum_b)} / {rng(sum_b_cpu)} |")
    print(f"| summarize_batch / simulate_batch 2 columns, wall in the same repeat | "
          f"{rng([a / b for a, b in zip(sum_b, sb2)], 'x')} |")
    print(f"| summary rows through frames (simulate_batch + summary_row, the path before), one core, CPU | "
          f"{rng(old_cpu)} |")
    print(f"| CPU: rows through frames / summarize_batch / simulate_batch 2 columns, same repeat | "
          f"{rng([a / b for a, b in zip(old_cpu, sb2_cpu)], 'x')} / "
          f"{rng([a / b for a, b in zip(sum_b_cpu, sb2_cpu)], 'x')} / 1 |")
    print(f"| sweep + analyze, end to end on 2 cores | {rng(e2e)} |")
    ratios2 = [a / b for a, b in zip(e2e, sb2)]
    ratios9 = [a / b for a, b in zip(e2e, sb9)]
    print(f"| end to end / simulate_batch alone (2 columns), same repeat | {rng(ratios2, 'x')} |")
    print(f"| end to end / simulate_batch alone (summary columns), same repeat | {rng(ratios9, 'x')} |")
    print(f"| same, `output.energy=false` (no energy residual), end to end / simulate_batch 2 columns | "
          f"{rng([a / b for a, b in zip(e2e_ne, sb2)], 'x')} |")
    print(f"| CPU time: simulate_batch 2 columns / summary columns / sweep + analyze (all processes) | "
          f"{rng(sb2_cpu)} / {rng(sb9_cpu)} / {rng(e2e_cpu)} |")
    print(f"| CPU time, sweep + analyze / 2 / simulate_batch 2 columns (the ratio on 2 idle cores) | "
          f"{rng([a / 2 / b for a, b in zip(e2e_cpu, sb2_cpu)], 'x')} |")
    print(f"| `analyze` of 10,000 summaries, in process | {rng(analyze_in)} |")
    print(f"| summary bytes per run ({n_files} files) | {rng(per_run, 'B', 0)} |")
    print(f"| expand configs/model4-10k.toml ({n:,} runs) | {expand_10k:.2f} s |")
    print(f"| expand configs/model4-100k.toml ({n_big:,} runs) | {expand_100k:.2f} s |")
    if big_wall:
        print(f"| `musclepipe sweep configs/model4-100k.toml --jobs 2`, wall | {rng(big_wall)} |")
        # the target, <= 60 s when simulate_batch did the 10,000 runs in 4.3 s on one core, is
        # a ratio of 60 / 43 = 1.40 to simulate_batch, which carries over to a slower or faster machine
        print(f"| same / (simulate_batch 2 columns of the last repeat x 10); the issue's 60 s at its 4.3 s per 10,000 is 1.40x | "
              f"{big_wall[0] / sb_big:.2f}x {'<=' if big_wall[0] / sb_big <= 60 / 43 else '>'} 1.40x |")
        print(f"| same, summary bytes per run | {big_bytes:.0f} B |")
    if layout:
        print("\n| traces, 160 Model-4 runs of 2 s | layout | bytes | files | write | load one run |")
        print("|---|---|---|---|---|---|")
    for label, row in layout.items():
        for lay, v in row.items():
            print(f"| {label} | {lay} | {v['bytes'] / 1e6:.2f} MB | {v['files']} | {v['write_s']:.2f} s | "
                  f"{v['load_s'] * 1e3:.1f} ms |")
    print(f"\nload average at end: {load_end:.2f}\n\nlast output: {out_sweep}")
    if big_wall:
        print(f"    {out_big}")
    if args.root is None:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
