"""What the summary asks of the kernel (not a test): ``python benchmarks/bench_summary_kernel.py``.

The kernel calls of ``summarize_batch`` on every 3rd run of configs/model4-10k.toml (3,334 Model-4
runs of 2 s), one core, CPU time, alternated ``--repeats`` times: the summary's own columns (the
SE force, CE length and CE velocity at every sample; the energy terms, the total length and the
stimulus count at the last), without the energy terms (``energy=False``), without any
last-sample column, and the two columns of ``bench_datapath.py``'s baseline.  Prints each as a
ratio to the baseline in the same repeat (median over the repeats), so that what a summary
costs beyond the two columns the saturation and ending points need is read off directly; and
``summarize_batch`` of the same runs, whose difference from the first row is the rows' cost.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=10)
    args = ap.parse_args()

    from musclepipe.numerics import solve
    from musclepipe.numerics.batch_summary import summarize_batch, summary_columns
    from musclepipe.numerics.options import options_of
    from musclepipe.pipeline import expand, load_config
    from musclepipe.pipeline.chunks import warm_up

    warm_up({4})
    runs = expand(load_config(ROOT / "configs" / "model4-10k.toml"))[::3]
    specs = [solve.RunSpec(r.frequency, r.load) for r in runs]
    setup, specs, params = solve.prepare_batch(4, specs, options_of(None, duration=2.0))
    full, last = summary_columns(False, False)
    _, last_no_energy = summary_columns(False, False, energy=False)
    two = solve.check_columns({"se_force_N", "ce_length_mm"})
    variants = {
        f"the summary's: {len(full)} columns every sample, {len(last)} at the last": (full, last),
        f"without the energy terms (energy=False): {len(last_no_energy)} at the last": (full, last_no_energy),
        f"{len(full)} columns every sample, none at the last": (full, ()),
        "the baseline's 2 columns (se_force_N, ce_length_mm)": (two, ()),
    }

    def cpu(cols, last_cols) -> float:
        t = time.process_time()
        for _ in solve.kernel_calls(setup, specs, params, None, cols, last_cols):
            pass
        return time.process_time() - t

    times: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(args.repeats):
        for k, v in variants.items():
            times[k].append(cpu(*v))
    rows: list[float] = []  # summarize_batch whole: the same kernel calls and the rows from them
    for _ in range(args.repeats):
        t = time.process_time()
        summarize_batch(4, specs, 2.0)
        rows.append(time.process_time() - t)
    times["summarize_batch: the summary's kernel calls and the rows made from them"] = rows
    base = times["the baseline's 2 columns (se_force_N, ce_length_mm)"]
    print(f"| kernel calls of {len(specs):,} Model-4 runs of 2 s, one core | CPU s (median) | / baseline, same repeat (median) |")
    print("|---|---|---|")
    for k, v in times.items():
        print(f"| {k} | {statistics.median(v):.3f} | {statistics.median([a / b for a, b in zip(v, base)]):.3f} |")


if __name__ == "__main__":
    main()
