"""Benchmark of ``musclepipe sensitivity`` (not a test): ``python benchmarks/bench_sensitivity.py [--samples N] [--jobs J]``.

Sobol with N = 1024 (Saltelli, with S2) over the 8 mechanical parameters of
configs/sensitivity-thesis.toml (+-20 %): 1024 * (2*8 + 2) = 18,432 runs of Model 1 at 100 Hz,
one output set (saturation point, ending point, build-up time), summaries only.  Measured in
one run, after the kernels are compiled:

* ``simulate_batch`` alone on the same 18,432 runs, one core, in this process (the summary's
  nine columns, grouped by RK4 substeps as the sweep groups them, results dropped): the floor;
* ``musclepipe sensitivity CONFIG --data D --out O --jobs J`` (a subprocess, interpreter start
  included), end to end into a fresh data directory: wall and CPU of every process, and the
  study's own split (sweep, from OUT/study.json);
* the same command again: everything cached (reads the summaries, analyses, plots).

Prints Markdown.  The machine is shared: the ratio to ``simulate_batch`` in the same run is
the steadier number.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "musclepipe.cli.main"]
PARAMS = ("se_stiffness", "pe_stiffness", "pe_damping", "muscle_mass", "load_mass", "newtons_per_gram",
          "twitch_time_scale", "twitch_amplitude_scale")


def config_text(samples: int) -> str:
    lines = ["[sensitivity]", 'name = "bench"', "model = 1", "frequency = 100", f"samples = {samples}", "seed = 1",
             'outputs = ["saturation_point_N", "ending_point_mm", "buildup_time_s"]', "[sensitivity.parameters]"]
    return "\n".join(lines + [f"{p} = {{relative = 0.2}}" for p in PARAMS]) + "\n"


def _children_cpu() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def simulate_batch_alone(runs, per_call: int = 96) -> tuple[float, float]:
    from musclepipe.numerics.solve import RunSpec, simulate_batch
    from musclepipe.pipeline.summaries import kernel_columns

    groups: dict = {}
    for r in runs:
        groups.setdefault(r.group_key(), []).append(r)
    cols = [c for c in kernel_columns(1, None, False) if c != "time_s"]
    c0, t0 = time.process_time(), time.perf_counter()
    for g in groups.values():
        r0 = g[0]
        for i in range(0, len(g), per_call):
            part = g[i:i + per_call]
            res = simulate_batch(r0.model, [RunSpec(r.frequency, r.load, dict(r.overrides)) for r in part],
                                 r0.duration, substeps=r0.substeps, columns=cols)
            del res
    return time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1024)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    from musclepipe.numerics.warmup import compile_all
    from musclepipe.pipeline.points_sweep import point_runs
    from musclepipe.studies.sensitivity import study_from_dict
    from musclepipe.studies.sensitivity.design import sample
    from musclepipe.studies.sensitivity.study import design_of

    import tomllib

    compile_all()
    text = config_text(a.samples)
    cfg = study_from_dict(tomllib.loads(text))
    t0 = time.perf_counter()
    x = sample(design_of(cfg))
    t_sample = time.perf_counter() - t0
    t0 = time.perf_counter()
    runs = point_runs(1, [dict(zip(cfg.names, map(float, row))) for row in x], [100])
    t_expand = time.perf_counter() - t0
    sb_wall, sb_cpu = simulate_batch_alone(runs)
    with tempfile.TemporaryDirectory() as tmp:
        conf = Path(tmp) / "bench.toml"
        conf.write_text(text)
        cmd = [*CLI, "sensitivity", str(conf), "--data", f"{tmp}/data", "--out", f"{tmp}/out", "--jobs", str(a.jobs)]
        walls, cpus = [], []
        for _ in range(2):  # fresh, then everything cached
            c0, t0 = _children_cpu(), time.perf_counter()
            r = subprocess.run(cmd, capture_output=True, text=True)
            walls.append(time.perf_counter() - t0)
            cpus.append(_children_cpu() - c0)
            if r.returncode != 0:
                raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
            if _ == 0:
                study = json.loads((Path(tmp) / "out" / "study.json").read_text())
                line = r.stdout.strip()
    load = os.getloadavg()[0]
    print(f"## bench_sensitivity: Sobol N = {a.samples}, D = {len(cfg.names)}, {len(runs):,} runs of Model 1 "
          f"(1 s, 100 Hz), summaries only, --jobs {a.jobs}; load average {load:.1f}\n")
    print("| measure | value |\n|---|---|")
    print(f"| Saltelli sampling (SALib) | {t_sample:.2f} s |")
    print(f"| making the {len(runs):,} runs (content-addressed ids) | {t_expand:.2f} s |")
    print(f"| `simulate_batch` alone, one core, the summary's 9 columns, wall / CPU | {sb_wall:.2f} s / {sb_cpu:.2f} s |")
    print(f"| `musclepipe sensitivity`, fresh data directory, end to end, wall | {walls[0]:.2f} s |")
    print(f"| same, of which the sweep (study.json) | {study['sweep']['wall_s']:.2f} s |")
    print(f"| same, CPU of every process | {cpus[0]:.2f} s |")
    print(f"| end to end / (`simulate_batch` one core / {a.jobs}), wall in this run | {walls[0] / (sb_wall / a.jobs):.2f}x |")
    print(f"| CPU of end to end / `simulate_batch` CPU | {cpus[0] / sb_cpu:.2f}x |")
    print(f"| `musclepipe sensitivity` again, every run cached, wall | {walls[1]:.2f} s |")
    print(f"\n`{line}`")


if __name__ == "__main__":
    main()
