"""Signals in a sweep: two or more SIGINT/SIGTERM a few hundredths of a second apart,
at any moment, end the sweep within a few seconds with exit 130, no traceback, completed runs
kept, no temporary file left, and a summary that counts what is on disk.

Before the fix, two signals 0.01-0.15 s apart hung the pool sweep (workers waiting on the pool's
queue lock, the parent waiting to join them), a third signal printed a KeyboardInterrupt
traceback, and the summary said "45 computed" with 64 files on disk.  Timing bounds are loose
(this runs on loaded 2-core machines) but well below "forever": the sweep must end within
``BOUND_S`` of the first signal; it is designed to end within ``GRACE_S`` + ~1 s.
"""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from test_sweep_kill import CONFIG, check_readers_see_only_whole_runs, cli

from musclepipe.pipeline import complete_ids, expand, load_config
from musclepipe.pipeline.execute import GRACE_S
from musclepipe.pipeline.store import stale_temp_files

#: the first signal to the exit, at most (the design: GRACE_S, then the workers are killed)
pytestmark = pytest.mark.slow  # processes signalled or killed mid-sweep

BOUND_S = GRACE_S + 8.0
SUMMARY = re.compile(r"(\d+) runs: (\d+) computed, (\d+) already complete, (\d+) failed, (\d+) missing")


def _start(tmp_path: Path, jobs: int, stop: float = 40.0):
    cfg = tmp_path / "sig.toml"
    cfg.write_text(CONFIG.format(stop=stop))  # 5 x 400 runs: far more than can finish
    data = tmp_path / "data"
    p = subprocess.Popen(cli("sweep", cfg, "--data", data, "--jobs", jobs, "--chunk-size", "2"),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    return cfg, data, p


def _wait_for_runs(data: Path, p, n: int) -> None:
    deadline = time.monotonic() + 120
    while len(complete_ids(data, check=False)) < n and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    assert p.poll() is None, p.communicate()


def _wait_for_manifest(data: Path, p) -> None:
    """Until the sweep has written its manifest (it has started: imports done, runs expanded)."""
    deadline = time.monotonic() + 120
    while not (data / "sweeps").is_dir() or not list((data / "sweeps").glob("*.json")):
        assert p.poll() is None and time.monotonic() < deadline, p.communicate()
        time.sleep(0.005)


def _signal_and_finish(p, sigs, gaps) -> tuple[str, str, float]:
    t0 = time.monotonic()
    for i, sig in enumerate(sigs):
        if i:
            time.sleep(gaps[i - 1])
        os.killpg(p.pid, sig)  # as a terminal's Ctrl-C does: the whole process group
    try:
        out, err = p.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        pytest.fail(f"the sweep hung after {len(sigs)} signals {gaps}: {err[-2000:]}")
    return out, err, time.monotonic() - t0


def _check_after(cfg: Path, data: Path, p, out: str, err: str, elapsed: float, what) -> None:
    assert p.returncode == 130, (what, p.returncode, err[-3000:])
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, (what, err[-3000:])
    assert elapsed < BOUND_S, (what, elapsed)
    expected = {r.run_id for r in expand(load_config(cfg))}
    done = check_readers_see_only_whole_runs(data, expected)  # whole runs only, each once
    assert stale_temp_files(data) == [] and not list(data.rglob(".*.tmp")), what  # no temp file left
    m = SUMMARY.search(out)
    assert m, (what, out, err[-2000:])
    total, computed, cached, failed, missing = map(int, m.groups())
    assert (total, failed) == (len(expected), 0), what
    assert computed + cached == len(done), (what, out, len(done))  # the summary counts what is on disk
    assert missing == total - len(done), (what, out)
    assert f"interrupted: {missing} runs missing" in err, (what, err[-2000:])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_two_or_three_signals_in_quick_succession_never_hang_the_pool(tmp_path, sig):
    seed = random.randrange(10**6)
    rng = random.Random(seed)
    for attempt, n_signals in enumerate((2, 2, 3)):
        sub = tmp_path / str(attempt)
        sub.mkdir()
        cfg, data, p = _start(sub, jobs=2)
        _wait_for_runs(data, p, rng.randint(4, 20))
        gaps = [rng.uniform(0.01, 0.15) for _ in range(n_signals - 1)]
        out, err, elapsed = _signal_and_finish(p, [sig] * n_signals, gaps)
        _check_after(cfg, data, p, out, err, elapsed, (seed, attempt, n_signals, gaps))


def test_mixed_signal_burst_in_process(tmp_path):
    """--jobs 1 (the sweep runs in this process): SIGINT, SIGTERM, SIGINT, SIGINT."""
    seed = random.randrange(10**6)
    rng = random.Random(seed)
    cfg, data, p = _start(tmp_path, jobs=1)
    _wait_for_runs(data, p, 6)
    gaps = [rng.uniform(0.01, 0.15) for _ in range(3)]
    out, err, elapsed = _signal_and_finish(p, [signal.SIGINT, signal.SIGTERM, signal.SIGINT, signal.SIGINT], gaps)
    _check_after(cfg, data, p, out, err, elapsed, (seed, gaps))


def test_signals_at_random_moments_from_start_up_on(tmp_path):
    """A burst of 2-4 signals at a random moment after the sweep started (expansion, manifest,
    warm-up, the first chunks): always exit 130 within the bound, no traceback."""
    seed = random.randrange(10**6)
    rng = random.Random(seed)
    for attempt in range(3):
        sub = tmp_path / str(attempt)
        sub.mkdir()
        cfg, data, p = _start(sub, jobs=2)
        _wait_for_manifest(data, p)
        time.sleep(rng.uniform(0.0, 1.0))
        n = rng.randint(2, 4)
        gaps = [rng.uniform(0.01, 0.15) for _ in range(n - 1)]
        sigs = [rng.choice([signal.SIGINT, signal.SIGTERM]) for _ in range(n)]
        out, err, elapsed = _signal_and_finish(p, sigs, gaps)
        _check_after(cfg, data, p, out, err, elapsed, (seed, attempt, sigs, gaps))


def test_a_long_worker_chunk_is_cut_short(tmp_path):
    """A chunk that would run for minutes (absurd substeps) in a pool worker: one signal stops
    the sweep within the bound (the workers, which ignore signals, are killed after the grace)."""
    cfg = tmp_path / "slow.toml"
    cfg.write_text('[sweep]\nname = "slow"\nmodels = 4\nfrequencies = [20, 40]\nduration = 2.0\nsubsteps = 200000\n')
    data = tmp_path / "data"
    p = subprocess.Popen(cli("sweep", cfg, "--data", data, "--jobs", 2), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    _wait_for_manifest(data, p)
    time.sleep(3.0)  # into the kernel calls (each would take minutes)
    out, err, elapsed = _signal_and_finish(p, [signal.SIGINT], [])
    assert p.returncode == 130 and "Traceback" not in err, err[-3000:]
    assert elapsed < BOUND_S, elapsed
    assert "0 computed" in out and "2 missing" in out, out
    assert not list(data.rglob(".*.tmp"))
