"""Derived outputs that are never stale, manifests rebuilt, bad scheduler addresses and data
paths refused in one line, failure records named right."""

from __future__ import annotations

import errno
import json
import os
import shutil

import pyarrow.parquet as pq
import pytest

from musclepipe.errors import InputError
from musclepipe.cli.tabular import markdown_rows
from musclepipe.pipeline import config_from_dict, expand, run_sweep
from musclepipe.pipeline.executors import dask
from musclepipe.pipeline.summaries import summary_files
from test_integrity import assert_exit, data, full_disk, invoke, template  # noqa: F401 - fixtures

STALE = "is stale"


def analyzed(d):
    r = invoke("analyze", "--data", d)
    assert_exit(r, 0)
    return d / "processed" / "points.parquet"


def assert_stale(d, tmp_path, *needles):
    """``compare`` refuses: one line, exit 2, no CSV written."""
    out = tmp_path / "cmp.csv"
    r = invoke("compare", "--data", d, "--out", out)
    assert_exit(r, 2)
    (line,) = [ln for ln in r.stderr.splitlines() if not ln.startswith("damaged ")]  # heal's own lines
    assert line.startswith("error: ") and all(n in line for n in needles), line
    assert "pass" not in r.stdout and not out.exists()


# ----------------------------------------------------------------------------- stale points


def test_compare_reads_points_that_match_the_dataset(data, tmp_path):
    _, d = data
    analyzed(d)
    r = invoke("compare", "--data", d, "--out", tmp_path / "cmp.csv")
    assert_exit(r, 2)  # a small sweep: the points are read, then its missing thesis cells refused
    assert STALE not in r.output and "have no thesis run" in r.stderr and not (tmp_path / "cmp.csv").exists()


def test_runs_removed_after_analyze_make_the_points_stale(data, tmp_path):
    _, d = data
    analyzed(d)
    shutil.rmtree(d / "runs")
    assert_stale(d, tmp_path, STALE, "made from 4 complete runs", "now has 0", "musclepipe analyze")
    r = invoke("analyze", "--data", d)  # nothing complete: exit 2, and the old points are gone
    assert_exit(r, 2)
    assert "no complete runs" in r.stderr and not (d / "processed" / "points.parquet").exists()
    assert_stale(d, tmp_path, "no points in", "musclepipe analyze")


def test_a_damaged_summary_file_after_analyze_makes_the_points_stale(data, tmp_path):
    _, d = data
    analyzed(d)
    victim = summary_files(d)[0]
    with open(victim, "r+b") as f:
        f.truncate(100)
    assert_stale(d, tmp_path, STALE, "now has 3")  # compare quarantined it: 3 runs complete


def test_an_analyze_that_failed_leaves_the_earlier_points_stale(data, tmp_path, monkeypatch):
    cfg, d = data
    analyzed(d)
    r = invoke("sweep", cfg, "loads=0.0,1.0,2.0", "--data", d, "--jobs", "1")  # two more runs
    assert_exit(r, 0)
    with full_disk(d / "processed", monkeypatch):
        assert_exit(invoke("analyze", "--data", d), 1)
    assert_stale(d, tmp_path, STALE, "made from 4 complete runs", "now has 6")
    analyzed(d)
    r = invoke("compare", "--data", d, "--out", tmp_path / "cmp.csv")  # fresh again: read, then its missing cells refused
    assert_exit(r, 2)
    assert STALE not in r.output and "have no thesis run" in r.stderr


def test_points_without_a_record_of_their_runs_are_stale(data, tmp_path):
    _, d = data
    path = analyzed(d)
    pq.write_table(pq.read_table(path).replace_schema_metadata({}), path)  # as analyze wrote them before
    assert_stale(d, tmp_path, STALE, "without a record of its runs")


def test_compare_out_pointing_at_a_directory_is_one_line(data, tmp_path):
    _, d = data
    analyzed(d)
    r = invoke("compare", "--data", d, "--out", tmp_path)
    assert_exit(r, 2)
    (line,) = r.stderr.splitlines()
    assert "is a directory" in line and str(tmp_path) in line


# ----------------------------------------------------------------------------- manifests


@pytest.mark.parametrize("content", [b"", b"{\"name\": \"he", b"[1, 2]"])
def test_a_damaged_manifest_is_rebuilt_from_the_runs(data, content):
    _, d = data
    (manifest,) = (d / "sweeps").glob("*.json")
    original = json.loads(manifest.read_text())
    manifest.write_bytes(content)
    r = invoke("status", "--data", d)
    assert_exit(r, 0)
    assert "rebuilt from the config its runs record" in r.stderr and "no sweeps" not in r.stdout
    rebuilt = json.loads(manifest.read_text())
    assert rebuilt["runs"] == original["runs"] and rebuilt["digest"] == original["digest"]
    assert ["heal", original["digest"], "4", "4", "0", "0"] in [row[:6] for row in markdown_rows(r.stdout)]


def test_a_manifest_whose_config_changed_is_not_rebuilt(data):
    cfg, d = data
    (manifest,) = (d / "sweeps").glob("*.json")
    manifest.write_bytes(b"")
    text = cfg.read_text()  # the module's config, which every copy's summaries name: put back below
    try:
        cfg.write_text(text.replace("duration = 0.2", "duration = 0.3"))  # other runs now
        r = invoke("status", "--data", d)
    finally:
        cfg.write_text(text)
    assert "the next `musclepipe sweep` of its config writes it again" in r.stderr
    assert not manifest.exists()


# ----------------------------------------------------------------------------- scheduler addresses


BAD_SCHEDULERS = ["tcp://127.0.0.1:99999", "tcp://[::1", "inproc://x", "tcp://:8786"]


@pytest.mark.parametrize("address", BAD_SCHEDULERS)
def test_a_bad_scheduler_address_is_an_input_error(address):
    with pytest.raises(InputError) as e:
        dask(scheduler=address)
    assert "\n" not in str(e.value) and address in str(e.value)


@pytest.mark.parametrize("address", BAD_SCHEDULERS[:3])
def test_a_bad_scheduler_address_is_one_line_exit_2_before_any_work(tmp_path, template, address):  # noqa: F811
    cfg, _ = template
    d = tmp_path / "d"
    r = invoke("sweep", cfg, "--data", d, "--scheduler", address)
    assert_exit(r, 2)
    (line,) = r.stderr.splitlines()
    assert line.startswith("error: --scheduler") and address in line
    assert not list(d.rglob("*.parquet"))


# ----------------------------------------------------------------------------- a data path that is not UTF-8


@pytest.mark.parametrize("command", ["sweep", "status", "analyze", "compare"])
def test_a_data_path_that_is_not_utf8_is_refused_in_one_line(tmp_path, template, command):  # noqa: F811
    cfg, src = template
    d = os.fsdecode(os.path.join(os.fsencode(tmp_path), b"x\xff"))
    if command != "sweep":  # a dataset there (copied under that name): Arrow cannot open its files
        shutil.copytree(src, d)
        before = sorted(os.listdir(d))
    args = ["sweep", cfg, "--jobs", "1"] if command == "sweep" else [command]
    r = invoke(*args, "--data", d)
    assert_exit(r, 2)
    (line,) = r.stderr.splitlines()
    assert "must be UTF-8" in line and "\\udcff" in line
    assert sorted(os.listdir(d)) == before if command != "sweep" else not os.path.exists(d)


def test_run_sweep_refuses_a_data_path_that_is_not_utf8(tmp_path):
    cfg = config_from_dict({"sweep": {"name": "u", "models": [1], "frequencies": [100], "duration": 0.05}})
    d = os.fsdecode(os.path.join(os.fsencode(tmp_path), b"x\xff"))
    with pytest.raises(InputError, match="must be UTF-8"):
        run_sweep(cfg, expand(cfg), d, jobs=1)
    assert not list((tmp_path).rglob("*.parquet"))


# ----------------------------------------------------------------------------- failure records


def test_a_failure_record_that_cannot_be_written_is_named(tmp_path):
    cfg = tmp_path / "fail.toml"
    cfg.write_text('[sweep]\nname = "f"\nmodels = 4\nfrequencies = 100\nduration = 0.05\nsubsteps = 1\n'
                   '[sweep.set]\npe_damping = 500.0\n')  # diverges (test_sweep_run)
    d = tmp_path / "d"
    d.mkdir()
    (d / "failed").write_text("a file where the failure records' folder goes")
    r = invoke("sweep", cfg, "--data", d, "--jobs", "1")
    assert r.exit_code == 1 and "Traceback" not in r.output
    (run_id,) = [ln.split()[1] for ln in r.stderr.splitlines() if ln.startswith("error ")]
    line = next(ln for ln in r.stderr.splitlines() if ln.startswith("error "))
    assert f"failed/{run_id}.json" in line and ".parquet" not in line, line
    assert os.strerror(errno.ENOTDIR) in line or os.strerror(errno.EEXIST) in line, line


# ----------------------------------------------------------------------------- atomic outputs


@pytest.mark.parametrize("option", ["--out", "--csv"])
def test_tables_outputs_on_a_full_disk_are_one_line_and_leave_nothing(tmp_path, monkeypatch, option):
    import pandas as pd

    from musclepipe.analysis import tables

    # the tables' text and ledger as if the runs were there (the writing is what is tested)
    monkeypatch.setattr(tables, "tables_markdown", lambda data: "| table |\n")
    monkeypatch.setattr(tables, "claims_frame", lambda data: pd.DataFrame({"name": ["x"], "explanation": [""]}))
    monkeypatch.setattr(tables, "claims_markdown", lambda ledger: "| claim |\n")
    out = tmp_path / "reports"
    target = out / ("t.md" if option == "--out" else "c.csv")
    with full_disk(out, monkeypatch):
        r = invoke("tables", *(["--claims"] if option == "--csv" else []), option, target)
        assert_exit(r, 1)
        (line,) = r.stderr.splitlines()
        assert line.startswith("error: tables: cannot write ") and target.name in line
        assert "No space left on device" in line
        assert sorted(p.name for p in out.rglob("*") if p.name != "filler") == []
