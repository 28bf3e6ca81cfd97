"""Benchmark of the integrity machinery (not a test): ``python benchmarks/bench_integrity.py``.

On configs/model4-1000.toml (1,000 Model-4 runs of 2 s), full traces and ``output.every=10
output.precision=float32``, each a fresh ``musclepipe sweep --jobs 2`` in a subprocess:

* the sweep with the fsyncs, and with ``os.fsync`` made a no-op (the same command otherwise:
  forked workers inherit the patch), alternated, ``--repeats`` times each;
* the fsync and rename calls of one sweep, counted by ``strace -f -c`` (if strace is there);
* on the written dataset: ``complete_ids`` with and without the cheap check, ``heal`` (what
  status/analyze/sweep run), ``verify`` (SHA-256 + every page checksum) and SHA-256 alone.

Prints Markdown.  Timings on a shared machine vary; the load average is printed with them.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "model4-1000.toml"
NO_FSYNC = "import os, sys; os.fsync = lambda fd: None; from musclepipe.cli.main import main; sys.argv[0] = 'musclepipe'; main()"
SMALL = ["output.every=10", "output.precision=float32"]


def sweep(data: Path, extra: list[str], fsync: bool, prefix: list[str] = ()) -> float:
    shutil.rmtree(data, ignore_errors=True)
    py = [sys.executable, "-m", "musclepipe.cli.main"] if fsync else [sys.executable, "-c", NO_FSYNC]
    t0 = time.perf_counter()
    r = subprocess.run([*prefix, *py, "sweep", str(CONFIG), *extra, "--data", str(data), "--jobs", "2"],
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(r.stderr)
    return time.perf_counter() - t0


def strace_counts(data: Path, extra: list[str]) -> dict[str, int]:
    out = data.with_suffix(".strace")
    sweep(data, extra, True, ["strace", "-f", "-c", "-o", str(out), "-e", "trace=fsync,fdatasync,rename,renameat,renameat2"])
    counts = {}
    for line in out.read_text().splitlines():
        parts = line.split()
        if len(parts) >= 5 and parts[-1] in ("fsync", "fdatasync", "rename", "renameat", "renameat2"):
            counts[parts[-1]] = int(parts[3])
    return counts


def best(f, repeats: int = 3) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--root", type=Path, default=None)
    a = ap.parse_args()
    from musclepipe.pipeline import complete_ids
    from musclepipe.pipeline.repair import heal

    root = Path(tempfile.mkdtemp(prefix="bench-integrity-", dir=a.root))
    subprocess.run([sys.executable, "-m", "musclepipe.cli.main", "compile", "-j", "1"], capture_output=True)
    print(f"load average {os.getloadavg()[0]:.1f}; {os.cpu_count()} cores; {root}\n")
    print("| 1,000 runs | with fsync (s) | fsync a no-op (s) | cost | fsync / rename calls |")
    print("|---|---|---|---|---|")
    for label, extra in (("full traces", []), ("every=10, float32", SMALL)):
        on, off = [], []
        for _ in range(a.repeats):
            on.append(sweep(root / "on", extra, True))
            off.append(sweep(root / "off", extra, False))
        calls = strace_counts(root / "traced", extra) if shutil.which("strace") else {}
        renames = sum(v for k, v in calls.items() if k.startswith("rename"))
        m_on, m_off = statistics.median(on), statistics.median(off)
        print(f"| {label} | {m_on:.2f} | {m_off:.2f} | {m_on - m_off:+.2f} s ({(m_on / m_off - 1) * 100:+.0f} %) | "
              f"{calls.get('fsync', '?')} / {renames or '?'} |")
    data = root / "on"  # the every=10 dataset, then the full one
    for label, extra in (("every=10, float32", SMALL), ("full traces", [])):
        if label == "full traces":
            sweep(data, extra, True)
        files = list(complete_ids(data, check=False).values())
        nbytes = sum(p.stat().st_size for p in files)
        t_list = best(lambda: complete_ids(data, check=False))
        t_check = best(lambda: complete_ids(data))
        t_heal = best(lambda: heal(data))
        t_sha = best(lambda: [hashlib.sha256(p.read_bytes()).digest() for p in files], 1)
        t_verify = best(lambda: heal(data, full=True, move=False), 1)
        print(f"\n{label}: {len(files)} files, {nbytes / 1e6:.1f} MB: listing {t_list * 1e3:.0f} ms, "
              f"listing + cheap check {t_check * 1e3:.0f} ms, heal (cheap) {t_heal * 1e3:.0f} ms, "
              f"SHA-256 of every file {t_sha:.2f} s, full verify {t_verify:.2f} s")
    shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
