"""Benchmark of the simulation core (not a test): `python benchmarks/bench_kernel.py`.

Model 4, 100 Hz, 5 N, 2 s through ``musclepipe.simulate`` (DataFrame included), one core,
after compile, and through the specialised single-run kernel of ``benchmarks/model4_kernel.py``
(the same numbers as a plain scalar loop; calls alternated with simulate's, so both meet the
machine alike); 96 loads through ``simulate`` one by one (the baseline) and through the batch
entry point with all, the required, two and no sample columns (DataFrames included, best of
seven calls, so that the later ones reuse output buffers: :mod:`musclepipe.numerics.buffers`); the
thesis grid (the five frequencies x 20 loads) through the batch entry point; the two-column
batch as the first call of a fresh process (best of three processes) and in two processes at
once (one per core); the naive
scipy baseline (solve_ivp RK45 at its default tolerance, one call per 1e-4 s interval) in the
same run; and the cold-cache compile time measured in a fresh interpreter with an empty
NUMBA_CACHE_DIR.  Prints a Markdown table.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import musclepipe as mp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import model4_kernel  # noqa: E402  (beside this file)


def _best_rate(fn, sim_seconds, repeats):
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return sim_seconds / best


def single_rates(repeats: int = 30) -> tuple[float, float]:
    """(simulate, the specialised kernel) for Model 4, 100 Hz, 5 N, 2 s: best of ``repeats``
    calls each, alternated.  The kernel's output is checked against simulate's first."""
    args = model4_kernel.arguments(100, 5.0, 2.0)
    worst = model4_kernel.check(100, 5.0, 2.0)
    if worst > 1e-12:
        raise SystemExit(f"the specialised kernel differs from simulate by {worst:.3g}")
    best = [np.inf, np.inf]
    for _ in range(repeats):
        for i, fn in enumerate((lambda: mp.simulate(4, 100, 5.0, 2.0), lambda: model4_kernel.run(*args))):
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return 2.0 / best[0], 2.0 / best[1]


def cold_compile_s() -> float:
    code = ("import time; t0 = time.perf_counter(); import musclepipe as mp; "
            "mp.simulate(4, 100, 5.0, 2.0); print(time.perf_counter() - t0)")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


def first_batch_rate(columns) -> float:
    """The 96-load batch once, in a fresh interpreter (kernels from the cache, compiled by a
    two-run batch first): every output buffer is new memory, none comes from the pool."""
    code = ("import time, numpy as np, musclepipe as mp; "
            "specs = [mp.RunSpec(100, x) for x in np.linspace(0.0, 10.0, 96)]; "
            f"mp.simulate_batch(4, specs[:2], 0.01, columns={tuple(columns)!r}); "
            f"t0 = time.perf_counter(); mp.simulate_batch(4, specs, 2.0, columns={tuple(columns)!r}); "
            "print(192.0 / (time.perf_counter() - t0))")
    return max(float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
               for _ in range(3))


def concurrent_batch_rates(columns, processes: int = 2) -> list[float]:
    """The 96-load batch in `processes` interpreters at once (one per core on this machine), each
    the best of seven calls after a short warm-up: what one core gives while the others work too
    (they share the memory bandwidth)."""
    code = ("import time, numpy as np, musclepipe as mp; "
            "specs = [mp.RunSpec(100, x) for x in np.linspace(0.0, 10.0, 96)]; "
            f"mp.simulate_batch(4, specs[:2], 0.01, columns={tuple(columns)!r}); "
            "t = time.time() + 1.0\nwhile time.time() < t: pass\n"  # start together
            "best = 1e9\nfor _ in range(7):\n"
            f"    t0 = time.perf_counter(); r = mp.simulate_batch(4, specs, 2.0, columns={tuple(columns)!r}); "
            "best = min(best, time.perf_counter() - t0); del r\n"
            "print(192.0 / best)")
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True) for _ in range(processes)]
    return [float(p.communicate()[0]) for p in procs]


def naive_scipy_rate(duration: float = 0.1) -> float:
    from musclepipe.numerics.reference import simulate_reference

    t0 = time.perf_counter()
    simulate_reference(4, 100, 5.0, duration, rtol=1e-3, atol=1e-6, method="RK45")
    return duration / (time.perf_counter() - t0)


#: Calls per batch row (best of them): a call lasts 30-140 ms, shorter than this VM's slow spells.
BATCH_REPEATS = 7
#: The columns the issue requires of every run (time_s comes with every frame).
REQUIRED = ("total_length_mm", "ce_length_mm", "ce_velocity_cm_s", "ce_velocity_filtered_cm_s", "se_force_N",
            "spindle_se_length_mm", "ia_rate_hz", "stimulus_frequency_hz")
#: What the saturation and ending points need.
POINTS = ("se_force_N", "ce_length_mm")


def main() -> None:
    mp.simulate(4, 100, 5.0, 2.0)  # compile (or load the cache)
    single, specialised = single_rates()
    specs = [mp.RunSpec(100, load) for load in np.linspace(0.0, 10.0, 96)]
    sim_s = 2.0 * len(specs)
    mp.simulate_batch(4, specs[:2], 2.0)
    one_by_one = _best_rate(lambda: [mp.simulate(4, s.frequency, s.load, 2.0) for s in specs], sim_s, 3)
    batch = {name: _best_rate(lambda c=cols: mp.simulate_batch(4, specs, 2.0, columns=c), sim_s, BATCH_REPEATS)
             for name, cols in (("all 19 columns", None), ("the 8 required columns", REQUIRED),
                                ("2 columns (saturation/ending points)", POINTS), ("no sample columns (time_s only)", ()))}
    # frequencies innermost, as a sweep expands them (simulate_batch puts equal ones side by side)
    grid = [mp.RunSpec(f, load) for load in np.linspace(0.0, 10.0, 20) for f in mp.FREQUENCIES_HZ]
    grid_s = 2.0 * len(grid)
    on_grid = {name: _best_rate(lambda c=cols: mp.simulate_batch(4, grid, 2.0, columns=c), grid_s, BATCH_REPEATS)
               for name, cols in (("2 columns", POINTS), ("no sample columns", ()))}
    fresh_2 = first_batch_rate(POINTS)
    both = concurrent_batch_rates(POINTS)
    # what the output alone costs: the first write of a fresh buffer of all 19 columns (page
    # faults included), against the same writes into memory already touched
    n = 20001
    t0 = time.perf_counter()
    buf = np.empty((len(specs), 19, n))
    buf.fill(0.0)
    fresh_ns = (time.perf_counter() - t0) / (len(specs) * n) * 1e9
    t0 = time.perf_counter()
    buf.fill(1.0)
    touched_ns = (time.perf_counter() - t0) / (len(specs) * n) * 1e9
    del buf
    naive = naive_scipy_rate()
    cold = cold_compile_s()
    rows = {
        "simulate (Model 4, 100 Hz, 5 N, 2 s), simulated s per wall s": single,
        "the specialised single-run Model 4 kernel (benchmarks/model4_kernel.py), simulated s per wall s": specialised,
        "simulate / the specialised kernel": single / specialised,
        "96 loads through simulate one by one (baseline), simulated s per wall s": one_by_one,
        **{f"simulate_batch (96 loads), {k}, simulated s per wall s": v for k, v in batch.items()},
        **{f"simulate_batch (thesis grid: 5 frequencies x 20 loads), {k}, simulated s per wall s": v
           for k, v in on_grid.items()},
        "simulate_batch (96 loads), 2 columns, first call in a fresh process, simulated s per wall s": fresh_2,
        "simulate_batch (96 loads), 2 columns, two processes at once, the slower one, simulated s per wall s": min(both),
        "simulate_batch, all columns, vs one by one": batch["all 19 columns"] / one_by_one,
        "simulate_batch, no sample columns, ns per run and sample": 1e9 / (batch["no sample columns (time_s only)"] / 2.0 * 20001),
        "first write of a fresh 19-column buffer, ns per run and sample": fresh_ns,
        "the same writes into touched memory, ns per run and sample": touched_ns,
        "naive scipy solve_ivp per interval, simulated s per wall s": naive,
        "speed-up of simulate over the naive baseline": single / naive,
        "cold-cache compile + first run, s": cold,
    }
    print("| measure (one core) | value |\n|---|---|")
    for k, v in rows.items():
        print(f"| {k} | {v:,.2f} |" if abs(v) < 10 else f"| {k} | {v:,.1f} |")
    print(json.dumps({"single": single, "specialised": specialised, "one_by_one": one_by_one, "batch": batch, "grid": on_grid, "fresh_2": fresh_2, "concurrent_2": both,
                      "naive": naive, "cold_s": cold,
                      "fresh_ns": fresh_ns, "touched_ns": touched_ns}),
          file=sys.stderr)


if __name__ == "__main__":
    main()
