"""Kill safety: SIGKILL a real sweep at random points and resume (every file then verifies whole:
size, SHA-256, page checksums); two sweeps at once; Ctrl-C."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

import musclepipe as mp
from musclepipe.cli.tabular import markdown_rows
from musclepipe.pipeline import complete_ids, expand, load_config, load_run
from musclepipe.pipeline.store import stale_temp_files
from musclepipe.pipeline.summaries import summary_files

pytestmark = pytest.mark.slow  # processes signalled or killed mid-sweep

CONFIG = """
[sweep]
name = "killme"
models = 4
frequencies = [20, 40, 60, 80, 100]
loads = {{start = 0.0, stop = {stop}, step = 0.1}}  # stop excluded
duration = 0.5
"""
ROWS = 5001


def cli(*args):
    return [sys.executable, "-m", "musclepipe.cli.main", *map(str, args)]


def check_readers_see_only_whole_runs(data: Path, expected_ids: set[str]) -> set[str]:
    """Every visible file is a whole, readable run of this sweep; no run is there twice."""
    runs = data / "runs"
    if not runs.exists():
        return set()
    files = [p for p in runs.rglob("*.parquet") if not p.name.startswith(".")]
    ids = [p.stem for p in files]
    assert len(ids) == len(set(ids))
    assert set(ids) <= expected_ids
    for p in files:
        assert pq.ParquetFile(p).metadata.num_rows == ROWS, p
    if files:
        t = ds.dataset(runs, partitioning="hive").to_table(columns=["run_id"])
        assert t.num_rows == ROWS * len(files)
        assert set(t.column("run_id").to_pylist()) == set(ids)
    return set(ids)


def test_sigkill_at_random_points_then_resume(tmp_path):
    seed = random.randrange(10**6)
    rng = random.Random(seed)
    cfg = tmp_path / "kill.toml"
    cfg.write_text(CONFIG.format(stop=5.0))  # 5 x 50 runs: no attempt can finish them (each ends <= 40 runs on)
    expected = {r.run_id for r in expand(load_config(cfg))}
    total = len(expected)
    assert total == 250
    data = tmp_path / "data"
    kills = []
    for attempt in range(3):
        before = len(complete_ids(data))
        p = subprocess.Popen(cli("sweep", cfg, "--data", data, "--jobs", "2", "--chunk-size", "2"),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        if attempt == 0:  # somewhere in start-up (imports, expansion, manifest, first chunks)
            time.sleep(rng.uniform(0.2, 1.5))
        else:  # somewhere while runs are being written
            target = before + rng.randint(5, 40)
            deadline = time.monotonic() + 60
            while len(complete_ids(data)) < target and p.poll() is None and time.monotonic() < deadline:
                time.sleep(0.005)
            time.sleep(rng.uniform(0.0, 0.03))
        if p.poll() is not None:  # it ended before we killed it: that is a failure of its own
            pytest.fail(f"seed {seed}: sweep exited with {p.returncode} before the kill: {p.stderr.read()}")
        os.killpg(p.pid, signal.SIGKILL)  # the sweep and its workers, mid-whatever
        p.wait()
        kills.append((attempt, len(complete_ids(data))))
        assert p.returncode == -signal.SIGKILL, (seed, kills, p.stderr.read())
        check_readers_see_only_whole_runs(data, expected)
    assert 0 < len(complete_ids(data)) < total, (seed, kills)  # the kills interrupted real work
    n_before = len(complete_ids(data))
    r = subprocess.run(cli("sweep", cfg, "--data", data, "--jobs", "2"), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, (seed, r.stderr)
    assert f"{total - n_before} computed, {n_before} already complete, 0 failed, 0 missing" in r.stdout, (seed, r.stdout)
    assert check_readers_see_only_whole_runs(data, expected) == expected
    assert stale_temp_files(data) == []  # the resumed sweep removed what the killed writers left
    v = subprocess.run(cli("verify", "--data", data), capture_output=True, text=True, timeout=300)
    n_files = total + len(summary_files(data)) + 1  # run files, the chunks' summary files, the manifest
    assert v.returncode == 0 and f"{n_files} sound, 0 damaged" in v.stdout, (seed, v.stdout, v.stderr)
    for run_id in rng.sample(sorted(expected), 3):  # and what is there is right, to the bit
        df = load_run(data, run_id)
        cfgd = df.attrs["musclepipe"]["run"]
        ref = mp.simulate(4, cfgd["frequency_hz"], cfgd["load_N"], 0.5)
        assert np.array_equal(df.ce_length_mm.to_numpy(), ref.ce_length_mm.to_numpy()), (seed, run_id)
    st = subprocess.run(cli("status", "--data", data), capture_output=True, text=True)
    row = next(r for r in markdown_rows(st.stdout) if r[0] == "killme")
    assert row[2:6] == [str(total), str(total), "0", "0"]


def test_two_sweeps_at_once_on_one_data_dir(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text(CONFIG.format(stop=4.0))  # 200 runs
    b.write_text(CONFIG.format(stop=6.0).replace('"killme"', '"bigger"'))  # 300 runs, 200 shared
    ids_a = {r.run_id for r in expand(load_config(a))}
    ids_b = {r.run_id for r in expand(load_config(b))}
    assert ids_a < ids_b
    data = tmp_path / "data"
    procs = [subprocess.Popen(cli("sweep", c, "--data", data, "--jobs", "2", "--chunk-size", "2"),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in (a, b)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
        assert "0 failed, 0 missing" in out
    assert check_readers_see_only_whole_runs(data, ids_b) == ids_b
    st = subprocess.run(cli("status", "--data", data), capture_output=True, text=True).stdout
    rows = {r[0]: r[2:6] for r in markdown_rows(st)}
    assert rows["bigger"] == ["300", "300", "0", "0"] and rows["killme"] == ["200", "200", "0", "0"]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_sigterm_stops_cleanly_and_says_how_to_resume(tmp_path, sig):
    cfg = tmp_path / "int.toml"
    cfg.write_text(CONFIG.format(stop=40.0))  # 2,000 runs: far more than can finish before the signal
    data = tmp_path / "data"
    p = subprocess.Popen(cli("sweep", cfg, "--data", data, "--jobs", "2", "--chunk-size", "2"),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 60
    while len(complete_ids(data)) < 10 and time.monotonic() < deadline:
        time.sleep(0.005)
    os.killpg(p.pid, sig)  # as a terminal's Ctrl-C does: the whole process group
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "interrupted:" in err and "run the same command again to resume" in err
    done = check_readers_see_only_whole_runs(data, {r.run_id for r in expand(load_config(cfg))})
    assert 10 <= len(done) < 2000
    assert f"0 failed, {2000 - len(done)} missing" in out
