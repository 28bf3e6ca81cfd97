"""The pip user's commands: shipped configs by name, ``configs``, ``reproduce``, ``quick-release``,
``--config`` on the analysis commands, and ``compare`` on a dataset without the thesis's runs."""

from __future__ import annotations

from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from musclepipe.analysis.stages import STAGES, provenance_line
from musclepipe.cli.main import app
from musclepipe.cli.pipeline_commands import _run_stages
from musclepipe.pipeline import shipped

ROOT = Path(__file__).resolve().parents[1]


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture
def empty_folder(tmp_path, monkeypatch):
    """An empty working folder (no configs/ beside it), as a pip user starts; the notes said again."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(shipped, "_SAID", set())
    return tmp_path


def test_a_shipped_name_is_the_package_copy_and_says_so_once(empty_folder, capsys):
    assert shipped.resolve("thesis") == shipped.shipped_dir() / "thesis.toml"
    assert shipped.resolve("thesis.toml") == shipped.shipped_dir() / "thesis.toml"
    shipped.resolve("thesis")
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("config thesis: the copy shipped with musclepipe")
    assert "musclepipe configs copy thesis" in err[0]


def test_a_file_beats_a_shipped_name_and_a_path_with_a_folder_is_never_a_name(empty_folder, capsys):
    (empty_folder / "thesis").write_text("[sweep]\n")
    assert shipped.resolve("thesis") == Path("thesis")
    assert shipped.resolve("configs/thesis.toml") == Path("configs/thesis.toml")
    assert shipped.resolve("no-such-config") == Path("no-such-config")
    assert capsys.readouterr().err == ""


def test_sweep_reads_a_shipped_config_by_name_from_an_empty_folder(empty_folder):
    r = invoke("sweep", "thesis", "models=1", "--dry-run")
    assert r.exit_code == 0, r.output
    assert "config thesis: the copy shipped" in r.stderr and "## sweep thesis:" in r.stdout


def test_a_missing_config_path_names_the_shipped_copy(empty_folder):
    r = invoke("sweep", "configs/thesis.toml", "--dry-run")
    assert r.exit_code == 2
    assert r.stderr.strip() == ("error: config file 'configs/thesis.toml' not found (the shipped copy is `thesis`: "
                                "give that name, or `musclepipe configs copy thesis`)")


def test_configs_lists_every_shipped_config(empty_folder):
    r = invoke("configs")
    assert r.exit_code == 0
    names = [line.split()[0] for line in r.stdout.splitlines()]
    assert names == sorted(p.stem for p in (ROOT / "configs").glob("*.toml"))


def test_configs_copy_writes_the_file_and_never_over_one(empty_folder):
    r = invoke("configs", "copy", "quick-release", "mine")
    assert r.exit_code == 0, r.output
    assert (empty_folder / "mine" / "quick-release.toml").read_bytes() == (ROOT / "configs" / "quick-release.toml").read_bytes()
    (empty_folder / "mine" / "quick-release.toml").write_text("edited")
    again = invoke("configs", "copy", "quick-release", "mine")
    assert again.exit_code == 2 and again.stderr.count("\n") == 1 and "exists" in again.stderr
    assert (empty_folder / "mine" / "quick-release.toml").read_text() == "edited"
    bad = invoke("configs", "copy", "nope")
    assert bad.exit_code == 2 and bad.stderr.startswith("error: no shipped config 'nope': example, ")


def test_compare_on_an_empty_dataset_is_one_line_naming_the_commands_and_writes_nothing(empty_folder):
    (empty_folder / "d").mkdir()
    r = invoke("compare", "--data", "d", "--out", "d/c.csv")
    assert r.exit_code == 2
    assert r.stderr.strip() == ("error: compare: no points in 'd': run `musclepipe sweep thesis --data d` (if not done) "
                                "and `musclepipe analyze --data d` first")
    assert list((empty_folder / "d").iterdir()) == []


def test_compare_without_the_thesis_runs_is_one_line_and_exit_2(capsys):
    from musclepipe.analysis.tables import compare_rows
    from musclepipe.cli.compare_commands import _check_complete

    import pandas as pd

    rows = pd.DataFrame(compare_rows(lambda model, frequency, quantity: (None, None)))
    with pytest.raises(typer.Exit) as exc:
        _check_complete(rows, Path("d"))
    assert exc.value.exit_code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{len(rows)} of {len(rows)} cells" in err
    assert "`musclepipe sweep thesis --data d`" in err and "`musclepipe analyze --data d`" in err
    complete = rows.assign(verdict="pass")
    _check_complete(complete, Path("d"))  # nothing missing: no exit


def test_reproduce_runs_what_make_reproduce_ran_and_the_report_names_it():
    r = invoke("reproduce", "--dry-run", "--out", "rep", "--data", "dd")
    assert r.exit_code == 0
    lines = r.stdout.splitlines()
    assert lines[0] == "musclepipe compile" and lines[-1].startswith("musclepipe report --data dd --out rep")
    heads = {" ".join(line.split()[1:3]) for line in lines}
    assert heads >= {"sweep thesis", "sweep quick-release", "sweep figures", "tables --claims", "analyze --data",
                     "compare --data", "quick-release --data", "figures --data", "sensitivity sensitivity-thesis",
                     "identify-design --out"}
    assert all(f"`{line}`" in provenance_line("dd", "rep") for line in lines)


def test_every_stage_comes_after_the_stages_it_needs():
    seen: set = set()
    for s in STAGES:
        assert set(s.after) <= seen, s.name
        seen.add(s.name)


def test_a_failed_stage_stops_the_ones_after_it_and_is_named(capsys):
    from musclepipe.analysis.stages import Stage

    stages = (Stage("ok", ("--version",)), Stage("bad", ("models", "--format", "nope")),
              Stage("later", ("--version",), ("bad",)), Stage("side", ("--version",), ("ok",)))
    commands = {s.name: list(s.args) for s in stages}
    code = _run_stages(stages, commands, jobs=1)
    out, err = capsys.readouterr()
    assert code == 1
    assert "== ok: musclepipe --version" in out and "musclepipe " in out
    assert err.strip().splitlines()[-1].startswith("error: reproduce: stage bad failed (exit 2): musclepipe models")
    assert err.rstrip().endswith("; not run: later, side")  # nothing starts after a failure
    assert "== later" not in out and "== side" not in out


@pytest.mark.parametrize("command", [["tables"], ["figures", "--out", "f"], ["report", "--out", "r"],
                                     ["quick-release", "--out", "q"]])
def test_config_on_the_analysis_commands_is_checked_before_any_work(empty_folder, command):
    r = invoke(*command, "--config", "mine.toml", "--data", "d")
    assert r.exit_code == 2 and r.stderr.count("\n") == 1
    assert r.stderr.startswith("error: config file 'mine.toml' not found (shipped configs: example, ")
    assert sorted(p.name for p in empty_folder.iterdir()) == []


def test_tables_reads_the_runs_of_the_config_given(swept, empty_folder):
    """--config with a copy of the thesis config (a file, as a user's edited one) reads the same
    runs: Table 5.1 at 100 Hz is 13.78 N; a shipped name given says so on stderr."""
    assert invoke("configs", "copy", "thesis", "mine").exit_code == 0
    own = invoke("tables", "--config", "mine/thesis.toml", "--data", swept, "--format", "markdown")
    assert own.exit_code == 0, own.output
    assert "| 5.1 | 1 | 100 | saturation point (N) | 13.78 | 13.78" in own.stdout and own.stderr == ""
    named = invoke("tables", "--config", "thesis", "--data", swept, "--format", "markdown")
    assert named.stdout == own.stdout and named.stderr.startswith("config thesis: the copy shipped")


def test_sweep_and_analyze_console_processes_end_at_once_with_their_lines_and_exit_codes(tmp_path):
    """sweep and analyze end their console process without the interpreter's finalisation
    (options.end_at_once): their lines still reach a pipe whole with block-buffered stdout (no
    PYTHONUNBUFFERED), and the exit code is the command's (1: some runs failed)."""
    import os
    import subprocess
    import sys

    cfg = tmp_path / "tiny.toml"
    cfg.write_text('[sweep]\nname = "tiny"\nmodels = 4\nfrequencies = [100]\nloads = [1.0, 2.0]\nduration = 0.1\n'
                   'substeps = 1\n[sweep.set]\npe_damping = [49.0, 500.0]\n[sweep.output]\ntraces = false\n')
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    cli = [sys.executable, "-m", "musclepipe.cli.main"]
    data = tmp_path / "d"
    for args, code, line in ((["sweep", cfg, "--data", data, "--jobs", "2"], 1, "2 computed, 0 already complete, 2 failed"),
                             (["analyze", "--data", data], 0, "analysed 2 runs"),
                             (["sweep", cfg, "--data", data, "--jobs", "2"], 1, "0 computed, 2 already complete, 2 failed")):
        r = subprocess.run([*cli, *map(str, args)], capture_output=True, text=True, env=env)
        assert r.returncode == code and line in r.stdout, (args, r.returncode, r.stdout, r.stderr)
        assert code == 0 or "diverged" in r.stderr
