"""Sweeps whose driver does not hold the grid: the record as Parquet row groups, a dry run of a
million runs in bounded memory, the lazy runs equal to ``expand``'s, kill -9 and resume."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from musclepipe.pipeline import expand, load_config
from musclepipe.pipeline.chunks import chunk_sizer, plan_chunks, stream_chunks
from musclepipe.pipeline.expand import expand_grid, iter_blocks, iter_row_blocks
from musclepipe.pipeline.plan import arrow_u64, ids_u64, isin_sorted, summarised_u64
from musclepipe.pipeline.record import INLINE_RUNS, digest_u64
from musclepipe.pipeline.store import manifest_digest
from musclepipe.cli.tabular import markdown_rows

from conftest import cli_in_process

ROOT = Path(__file__).resolve().parents[1]

def _grid(name: str, n_loads: int, duration: float) -> str:
    """A summaries-only Model-4 config: 5 frequencies x ``n_loads`` loads 1 mN apart."""
    return (f'[sweep]\nname = "{name}"\nmodels = 4\nfrequencies = [20, 40, 60, 80, 100]\n'
            f"loads = {{start = 0.0, stop = {n_loads / 1000}, step = 0.001}}\nduration = {duration}\n"
            "[sweep.output]\ntraces = false\n")


def cli(*args):
    return [sys.executable, "-m", "musclepipe.cli.main", *map(str, args)]


def _reference(cfg):
    """What a sweep's runs are, eagerly: every grid's runs in order, a run named by several
    grids kept at its first place, naming each grid (and label) that has it."""
    runs, grids, labels = {}, {}, {}
    for g in cfg.grids:
        for r in expand_grid(g, cfg.output, cfg.relations):
            runs.setdefault(r.run_id, r)
            grids.setdefault(r.run_id, [])
            labels.setdefault(r.run_id, [])
            if g.index not in grids[r.run_id]:
                grids[r.run_id].append(g.index)
            if g.label and g.label not in labels[r.run_id]:
                labels[r.run_id].append(g.label)
    return [(i, tuple(grids[i]), tuple(labels[i]), r.config) for i, r in runs.items()]


def test_lazy_runs_are_expands_runs_in_its_order_with_its_grids_and_labels(tmp_path):
    """Several grids that share runs (the thesis config), one grid with a parameter axis, and grids
    with an excitation (its own key in the run id and the description)."""
    exc = tmp_path / "exc.toml"
    exc.write_text('[sweep]\nname = "exc"\nmodels = [4]\nfrequencies = [100]\nloads = [1.0, 2.0]\nduration = 0.05\n'
                   '[[sweep.grid]]\nexcitation = 0.5\n[[sweep.grid]]\nexcitation = {times = [0, 0.02], levels = [0, 1]}\n')
    for path, overrides in ((ROOT / "configs" / "thesis.toml", []), (ROOT / "configs" / "example.toml", []), (exc, [])):
        cfg = load_config(path, overrides)
        runs = expand(cfg)
        lazy = [r for b in iter_blocks(cfg, block=7) for r in b]
        assert [(r.run_id, r.grids, r.labels, r.config) for r in lazy] == _reference(cfg)
        assert [r.run_id for r in runs] == [r.run_id for r in lazy]
        rows = [x for b in iter_row_blocks(cfg, block=5) for x in b]
        assert rows == [(r.run_id, r.model, r.frequency, r.describe(), r.labels) for r in runs]
    thesis = expand(load_config(ROOT / "configs" / "thesis.toml"))
    assert len({r.run_id for r in thesis}) == len(thesis)
    assert any(len(r.grids) > 1 for r in thesis)  # the case the first-place pass is for


def test_streamed_chunks_cut_each_group_in_order():
    """Chunks made as blocks of runs arrive are each group's runs (those that may share a kernel
    call) cut in order: the chunks of the whole list, whatever the blocks."""
    runs = expand(load_config(ROOT / "configs" / "thesis.toml"))
    blocks = [runs[i:i + 13] for i in range(0, len(runs), 13)]
    for size in (None, 3, 16):
        sizer = chunk_sizer(len(runs), 2, size)
        groups: dict = {}
        for r in runs:
            groups.setdefault(r.group_key(), []).append(r)
        expected = sorted(tuple(r.run_id for r in g[i:i + sizer(g[0])])
                          for g in groups.values() for i in range(0, len(g), sizer(g[0])))
        got = sorted(tuple(r.run_id for r in c.runs) for c in stream_chunks(blocks, len(runs), "/x", False, {}, 2, size))
        assert got == expected, size
        assert sorted(tuple(r.run_id for r in c.runs) for c in plan_chunks(runs, "/x", False, {}, 2, size)) == expected


def test_the_chunk_count_of_a_summaries_sweep_is_known_without_making_its_runs(tmp_path):
    """The driver counts chunks (to start no more workers than there are) from the runs to do
    alone when every chunk holds the same number of runs; it makes them only when that is not
    enough, and then counts the same as by making them (a grid of several groups)."""
    from musclepipe.pipeline.chunks import count_chunks
    from musclepipe.pipeline.plan import Plan, survey, todo_blocks

    def _count_chunks(plan, sv, size, enough, per_chunk=None):
        return count_chunks(todo_blocks(plan, sv), sv.n_todo, size, enough, per_chunk)

    cfg = tmp_path / "c.toml"
    cfg.write_text(_grid("count", 40, 0.5).replace("models = 4", "models = [2, 4]"))  # 2 models: 2 groups
    plan = Plan.of_config(load_config(cfg))
    sv = survey(plan, tmp_path / "d")
    unread = Plan(plan.config, plan.total, lambda: iter(()), plan.traces, lambda: iter(()))  # no runs at all
    for chunk_size, enough in ((None, 2), (100, 2), (150, 3), (350, 2), (350, 4)):
        per = chunk_sizer(sv.n_todo, enough, chunk_size)
        summary_runs = per(next(plan.blocks())[0])
        made = _count_chunks(plan, sv, per, enough)
        assert _count_chunks(plan, sv, per, enough, summary_runs) == made
        if -(-sv.n_todo // summary_runs) >= enough:
            assert _count_chunks(unread, sv, per, enough, summary_runs) == made == enough
    # 400 runs in 2 groups of 200, chunks of 350: 400 / 350 gives 2, fewer than the 3 workers asked
    # for, so the runs are read, and make 2 chunks (one per group)
    per = chunk_sizer(sv.n_todo, 3, 350)
    assert _count_chunks(plan, sv, per, 3, 350) == 2


def test_ids_as_integers_round_trip_and_the_digest_is_the_manifests():
    import pyarrow as pa

    ids = [r.run_id for r in expand(load_config(ROOT / "configs" / "thesis.toml"))]
    u = ids_u64(ids)
    assert [f"{v:016x}" for v in u.tolist()] == ids
    assert np.array_equal(arrow_u64(pa.chunked_array([ids[:50], ids[50:]])), u)
    assert np.array_equal(arrow_u64(pa.array(ids).dictionary_encode()), u)
    assert np.array_equal(arrow_u64(pa.array(ids).slice(3, 40)), u[3:43])  # an offset into the buffers
    assert digest_u64(np.sort(u)) == manifest_digest(ids)
    many = np.sort(np.random.default_rng(1).integers(0, 2**63, 200_000, dtype=np.uint64))
    assert digest_u64(many) == manifest_digest(f"{v:016x}" for v in many.tolist())  # past one 65,536 block
    assert isin_sorted(np.sort(u[:10]), u).tolist() == [True] * 10 + [False] * (len(u) - 10)


@pytest.mark.slow
def test_a_sweep_over_inline_runs_writes_its_record_as_parquet_and_resumes_after_kill_9(tmp_path):
    n = 11_000  # runs of 10 ms: past the inline JSON list, in more than one planning block
    assert n > INLINE_RUNS
    cfg = tmp_path / "big.toml"
    cfg.write_text(_grid("big", n // 5, 0.01))
    data = tmp_path / "data"
    p = subprocess.Popen(cli("sweep", cfg, "--data", data, "--jobs", "2", "--chunk-size", "50"),
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 120
    while len(summarised_u64(data)) < 500 and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert p.poll() is None, p.stderr.read()
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    killed_at = len(summarised_u64(data))
    assert 500 <= killed_at < n
    r = subprocess.run(cli("sweep", cfg, "--data", data, "--jobs", "2"), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    done_now = len(summarised_u64(data))
    assert done_now == n
    assert f"{n} runs: {n - killed_at} computed, {killed_at} already complete, 0 failed, 0 missing" in r.stdout, r.stdout
    (manifest,) = (data / "sweeps").glob("*.json")
    doc = json.loads(manifest.read_text())
    assert "runs" not in doc and doc["n_runs"] == n
    record = pq.ParquetFile(data / "sweeps" / doc["record"])
    assert record.metadata.num_rows == n and record.num_row_groups >= 2  # written a block at a time
    t = record.read()
    assert t.column("run_id").to_pylist() == [r.run_id for r in expand(load_config(cfg), max_runs=n)]
    assert (data / "sweeps" / doc["record"]).stat().st_size < 40 * n  # bytes a run
    assert list((data / "sweeps").glob(".*.tmp")) == []  # the killed survey's record is gone
    st = cli_in_process("status", "--data", data)
    assert [row[2:6] for row in markdown_rows(st.stdout) if row[0] == "big"] == [[str(n), str(n), "0", "0"]], st.stdout
    v = cli_in_process("verify", "--data", data)
    assert v.returncode == 0 and "0 damaged" in v.stdout, (v.stdout, v.stderr)
    # a damaged manifest, then a damaged record: each rebuilt from the config its runs record
    for damaged in (manifest, data / "sweeps" / doc["record"]):
        damaged.write_bytes(b"")
        st = cli_in_process("status", "--data", data)
        assert "rebuilt from the config its runs record" in st.stderr, st.stderr
        assert [row[2:6] for row in markdown_rows(st.stdout) if row[0] == "big"] == [[str(n), str(n), "0", "0"]], st
        assert pq.ParquetFile(data / "sweeps" / doc["record"]).metadata.num_rows == n


@pytest.mark.slow
def test_a_dry_run_of_a_million_runs_lists_its_head_and_counts_in_bounded_memory(tmp_path):
    cfg = tmp_path / "million.toml"
    cfg.write_text(_grid("million", 200_000, 2.0))  # 5 x 200,000 loads
    peak_file = tmp_path / "peak_kb"
    child = ("import atexit, re, sys; from musclepipe.cli.main import main; "
             f"atexit.register(lambda: open({str(peak_file)!r}, 'w').write("
             "re.search(r'VmHWM:\\s+(\\d+) kB', open('/proc/self/status').read()).group(1))); "
             "sys.argv = ['musclepipe', *sys.argv[1:]]; main()")
    r = subprocess.run([sys.executable, "-c", child, "sweep", cfg, "--data", tmp_path / "D", "--dry-run",
                        "--max-runs", "1000000"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    title = r.stdout.splitlines()[0]
    assert "sweep million: 1000000 runs from 1 grid(s)" in title and "0 complete, 0 failed, 1000000 to run" in title
    assert "the first 20 listed" in title
    assert len(markdown_rows(r.stdout)) == 20
    peak_mb = int(peak_file.read_text()) / 1024
    assert peak_mb < 400, peak_mb  # a list of the runs: ~1.3 GB
    assert not (tmp_path / "D").exists()


def test_ctrl_c_while_a_million_runs_are_surveyed_stops_at_once_and_leaves_nothing(tmp_path):
    cfg = tmp_path / "million.toml"
    cfg.write_text(_grid("million", 200_000, 2.0))
    data = tmp_path / "data"
    p = subprocess.Popen(cli("sweep", cfg, "--data", data, "--max-runs", "1000000"), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 60
    while not (data / ".sweep.lock").exists() and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)  # the lock is taken just before the survey
    time.sleep(0.5)
    assert p.poll() is None
    os.killpg(p.pid, signal.SIGINT)
    t0 = time.monotonic()
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "Traceback" not in err, err
    assert time.monotonic() - t0 < 5
    assert "stopped before any run started (1000000 runs planned)" in err and "to resume" in err
    assert not list((data / "sweeps").glob("*")) if (data / "sweeps").exists() else True
    assert not list(data.rglob(".*.tmp"))
