"""Cost of reading every page of the summary files (their checksums verified) in the quick check
every command runs (docs/limits.md, Damaged summary files), on a data directory of 10,000 runs:
``musclepipe sweep configs/model4-10k.toml duration=0.2 --data D`` (summaries only), then
``python benchmarks/bench_pages.py D``.  Best of 7 alternated rounds, in one process:

* pages: ``integrity.whole_files`` over every summary file, its memo cleared (a command's first look);
* manifest: the sweep's manifest read and checked (``jsonfiles.checked_manifest``: depth, schema,
  digest, seal), its memo cleared;
* status: the ``musclepipe status`` command (CliRunner), with the page check and with it
  replaced by a pass-through (what the quick check cost before: footer only).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from typer.testing import CliRunner

from musclepipe.cli.main import app
from musclepipe.pipeline import integrity
from musclepipe.pipeline.summaries import summarised_ids, summary_files

ROUNDS = 7


def main(data: Path) -> None:
    files = summary_files(data)
    n_runs = len(summarised_ids(data))
    real_whole, real_pages = integrity.whole_files, integrity.pages_problem
    from musclepipe.pipeline import jsonfiles

    manifests = sorted((data / "sweeps").glob("*.json"))
    times = {"pages": [], "manifest": [], "status with pages": [], "status footer only": []}
    for _ in range(ROUNDS):
        integrity._PAGES_SEEN.clear()
        t0 = time.perf_counter()
        good, bad = real_whole(files)
        times["pages"].append(time.perf_counter() - t0)
        assert not bad
        jsonfiles._SEEN.clear()
        t0 = time.perf_counter()
        assert all(jsonfiles.checked_manifest(m)[1] is None for m in manifests)
        times["manifest"].append(time.perf_counter() - t0)
        for label, on in (("status with pages", True), ("status footer only", False)):
            integrity._PAGES_SEEN.clear()
            jsonfiles._SEEN.clear()
            if not on:
                integrity.whole_files = lambda fs: (list(map(Path, fs)), [])
                integrity.pages_problem = lambda p: None
            t0 = time.perf_counter()
            r = CliRunner().invoke(app, ["status", "--data", str(data)])
            times[label].append(time.perf_counter() - t0)
            integrity.whole_files, integrity.pages_problem = real_whole, real_pages
            assert r.exit_code == 0, r.output
    size = sum(f.stat().st_size for f in files)
    print(f"{n_runs} runs in {len(files)} summary files ({size / 1e6:.2f} MB); load {os.getloadavg()[0]:.1f}")
    for label, ts in times.items():
        print(f"{label}: best {min(ts) * 1e3:.1f} ms, median {sorted(ts)[len(ts) // 2] * 1e3:.1f} ms")
    print(f"status with/without the page check: {min(times['status with pages']) / min(times['status footer only']):.2f}x")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
