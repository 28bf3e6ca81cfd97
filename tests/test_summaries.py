"""Summary rows of a sweep: one file per chunk under DIR/summary, one schema, one-line reads,
resumable, optional traces, analyze from summaries, status, damaged files."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pyarrow.dataset as ds
import pyarrow.parquet as pq
from typer.testing import CliRunner

import musclepipe as mp
from musclepipe.analysis.points import analyze
from musclepipe.cli.main import app
from musclepipe.cli.tabular import markdown_rows
from musclepipe.pipeline import complete_ids, config_from_dict, expand, load_run, run_sweep
from musclepipe.pipeline.chunks import plan_chunks
from musclepipe.pipeline.summaries import PARAMETERS, read_summaries, summary_files

SWEEP = {"name": "summ", "models": 4, "frequencies": [60, 100], "loads": [0.0, 2.5, 5.0], "duration": 0.2,
         "set": {"se_stiffness": [1500.0, 3000.0]}}
N = 12


def cfg(traces: bool = True, **changes):
    return config_from_dict({"sweep": dict(SWEEP, output={"traces": traces}, **changes)})


def cli(*args, expect: int = 0):
    r = CliRunner().invoke(app, [*map(str, args)])
    assert r.exit_code == expect, r.output
    return r


def test_one_summary_file_per_chunk_one_schema_and_one_line_reads(tmp_path):
    data = tmp_path / "data"
    c = cfg(traces=False)
    runs = expand(c)
    s = run_sweep(c, runs, data, jobs=1, chunk_size=5)
    assert s.ok and s.computed == N
    files = summary_files(data)
    assert len(files) == len(plan_chunks(runs, str(data), False, {}, 1, 5)) == 3  # 5 + 5 + 2 runs, not 12 files
    # a second sweep varying another parameter writes files of the very same schema
    other = config_from_dict({"sweep": dict(SWEEP, name="other", set={"pe_damping": [49.0, 60.0]},
                                            output={"traces": False})})
    assert run_sweep(other, expand(other), data, jobs=1).ok
    schemas = {pq.read_schema(f).remove_metadata() for f in summary_files(data)}
    assert len(schemas) == 1
    names = schemas.pop().names
    assert set(PARAMETERS) <= set(names) and {"run_id", "saturation_point_N", "ending_point_mm"} <= set(names)
    ids = {r.run_id for r in runs} | {r.run_id for r in expand(other)}
    total = len(ids)
    assert total == 18  # the 6 runs of `other` at the thesis values (pe_damping 49, se_stiffness 1500) are the first sweep's
    t = ds.dataset(data / "summary").to_table()  # the one-line reads the README shows
    df = pd.read_parquet(data / "summary")
    assert t.num_rows == len(df) == total and df.run_id.is_unique
    assert set(df.run_id) == ids
    row = df[df.run_id == runs[7].run_id].iloc[0]
    assert row.se_stiffness == dict(runs[7].overrides)["se_stiffness"]
    assert row.pe_damping == 49.0  # the thesis's value where the run does not change it


def test_summary_rows_equal_summarize_of_simulate_and_traces_are_optional(tmp_path):
    data = tmp_path / "data"
    r = cli("sweep", Path("configs/example.toml").resolve(), "models=4", "frequencies=100", "loads=2.0",
            "se_stiffness=3000", "output.traces=false", "--data", data)
    assert "1 computed" in r.stdout
    assert not list(data.rglob("runs/**/*.parquet"))
    assert complete_ids(data) == {}
    (row,) = read_summaries(data).to_pylist()
    ref = mp.summarize(mp.simulate(4, 100, 2.0, 2.0, {"se_stiffness": 3000.0}))
    for k, v in ref.items():
        if k != "run_id":
            assert row[k] == v or (v != v and row[k] != row[k]), k
    # the same run with traces: the same id, the trace added, the summary not written twice
    r = cli("sweep", Path("configs/example.toml").resolve(), "models=4", "frequencies=100", "loads=2.0",
            "se_stiffness=3000", "--data", data)
    assert "1 computed, 0 already complete" in r.stdout
    assert list(complete_ids(data)) == [row["run_id"]]
    assert len(pd.read_parquet(data / "summary")) == 1


def test_resume_computes_only_what_is_not_summarised(tmp_path):
    data = tmp_path / "data"
    c = cfg(traces=False)
    runs = expand(c)
    assert run_sweep(c, runs[:5], data, jobs=1).computed == 5
    s = run_sweep(c, runs, data, jobs=1)
    assert (s.computed, s.cached) == (N - 5, 5)
    s = run_sweep(c, runs, data, jobs=1)
    assert (s.computed, s.cached) == (0, N)
    before = pd.read_parquet(data / "summary").sort_values("run_id", ignore_index=True)
    s = run_sweep(c, runs, data, jobs=2, force=True)  # recomputed: same rows, once each
    after = pd.read_parquet(data / "summary").sort_values("run_id", ignore_index=True)
    assert s.computed == N
    pd.testing.assert_frame_equal(before, after)
    # a traced sweep of the same runs: summarised but not traced is not complete
    t = cfg(traces=True)
    s = run_sweep(t, expand(t), data, jobs=1)
    assert s.computed == N and len(complete_ids(data)) == N and len(pd.read_parquet(data / "summary")) == N


def test_analyze_from_summaries_equals_the_points_of_the_traces(tmp_path):
    data = tmp_path / "data"
    c = cfg(traces=True)
    assert run_sweep(c, expand(c), data, jobs=2).ok
    points = analyze(data).set_index("run_id")
    assert len(points) == N
    for run_id in complete_ids(data):
        df = load_run(data, run_id)
        assert points.loc[run_id, "saturation_point_N"] == mp.saturation_point(df)
        assert points.loc[run_id, "ending_point_mm"] == mp.ending_point(df)
    assert set(points.end) == {"free"} and set(points.stimulation) == {"tetanus"}
    thesis = points.changed_parameters == "{}"  # se_stiffness 1500 N/m is the thesis's
    assert (points.thesis_parameters == thesis).all() and thesis.sum() == N // 2
    assert points.changed_parameters[~thesis].str.contains('"se_stiffness": 3000.0').all()


def test_status_counts_summaries_and_a_damaged_summary_file_is_not_counted(tmp_path):
    data = tmp_path / "data"
    c = cfg(traces=False)
    runs = expand(c)
    assert run_sweep(c, runs, data, jobs=1, chunk_size=4).ok
    row = next(r for r in markdown_rows(cli("status", "--data", data).stdout) if r[0] == "summ")
    assert row[2:7] == [str(N), str(N), "0", "0", "0"]  # runs complete failed missing traced
    victim = summary_files(data)[0]
    lost = set(pq.read_table(victim).column("run_id").to_pylist())
    victim.write_bytes(victim.read_bytes()[:1000])  # a power loss after the rename
    r = cli("status", "--data", data)
    row = next(r for r in markdown_rows(r.stdout) if r[0] == "summ")
    assert row[2:6] == [str(N), str(N - 4), "0", "4"]
    # status runs the integrity check first: the file is moved to the quarantine, in one line
    assert f"damaged summary/{victim.name}: truncated" in r.stderr and len(r.stderr.splitlines()) == 1
    assert (data / "quarantine" / "summary" / victim.name).exists() and not victim.exists()
    assert len(analyze(data)) == N - 4  # analyze reads the rest, no traceback
    s = run_sweep(c, runs, data, jobs=1)
    assert (s.computed, s.cached) == (4, N - 4)
    assert lost <= set(read_summaries(data).column("run_id").to_pylist())


def test_expansion_gives_the_ids_of_single_runs():
    """The cached template of a grid's runs gives each run the id make_run's config hashes to."""
    from musclepipe.pipeline.expand import canonical_json, run_id_of

    for r in expand(cfg(loads=[0.0, 0.1, 1e-17, 7.77, 19.999])):
        assert r.run_id == run_id_of(r.config)
        assert canonical_json(r.config).count('"load_N":') == 1
    assert len({r.run_id for r in expand(cfg())}) == N


def test_a_traced_run_without_its_trace_file_is_not_complete(tmp_path):
    data = tmp_path / "data"
    c = cfg(traces=True)
    runs = expand(c)
    assert run_sweep(c, runs, data, jobs=1).ok
    victim = next(iter(complete_ids(data).values()))
    victim.unlink()  # as a chunk killed between its summary file and its trace files leaves it
    row = next(r for r in markdown_rows(cli("status", "--data", data).stdout) if r[0] == "summ")
    assert row[2:7] == [str(N), str(N - 1), "0", "1", str(N - 1)]
    s = run_sweep(c, runs, data, jobs=1)
    assert (s.computed, s.cached) == (1, N - 1) and victim.exists()
    assert len(pd.read_parquet(data / "summary")) == N  # its row is not written twice


def test_a_sweep_without_energy_writes_the_same_rows_but_the_residual(tmp_path):
    """``output.energy=false`` from the command line: the same run ids and rows, a NaN energy
    residual, and the file says so in its metadata."""
    import math

    from conftest import cli_in_process

    from musclepipe.pipeline.io import read_metadata, read_table

    cfg = tmp_path / "c.toml"
    cfg.write_text('[sweep]\nname = "e"\nmodels = 4\nfrequencies = [20, 100]\nloads = [0.0, 3.0]\nduration = 0.3\n'
                   "[sweep.output]\ntraces = false\n")
    rows = {}
    for energy in ("true", "false"):
        data = tmp_path / energy
        r = cli_in_process("sweep", str(cfg), "--data", str(data), "--jobs", "1", f"output.energy={energy}")
        assert r.returncode == 0, r.stderr
        rows[energy] = {}
        for f in sorted((data / "summary").glob("*.parquet")):
            t = read_table(f)
            assert read_metadata(t).get("energy", True) is (energy == "true")
            rows[energy].update((row["run_id"], row) for row in t.to_pylist())
    assert rows["true"].keys() == rows["false"].keys() and len(rows["true"]) == 4
    def same(x, y):
        return x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))

    for run_id, a in rows["true"].items():
        b = rows["false"][run_id]
        assert a["energy_residual"] < 1e-5 and math.isnan(b["energy_residual"])
        assert list(a) == list(b) and all(same(a[k], b[k]) for k in a if k != "energy_residual")
