"""CLI conventions (docs/cli.md) (version, completion, typed options, one meaning per short
flag, one-line usage errors, tables), units a person can type, and exports (.csv, .mat, export)."""

from __future__ import annotations

import warnings
from importlib.metadata import version

import numpy as np
import pandas as pd
import pytest
import scipy.io
from conftest import cli_in_process

import musclepipe as mp
from musclepipe.model.parameters import BY_NAME, implausible, resolve
from musclepipe.model.units import ImplausibleValue
from musclepipe.pipeline import ConfigError, config_from_dict, expand, run_sweep


def _cli(*args):
    return cli_in_process(*args)


def _one_error_line(r, needle: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], r.stderr
    return lines[0]


# ----------------------------------------------------------------------------- units


@pytest.mark.parametrize("typed,si", [
    ("30mm", 0.030), ("30 mm", 0.030), ("0.03m", 0.030), ("3cm", 0.030), ("3e4 um", 0.030), ("30µm", 30e-6),
])
def test_a_length_typed_with_its_unit_is_converted_to_metres(typed, si):
    assert resolve({"pe_rest_length": typed})["pe_rest_length"] == pytest.approx(si, rel=1e-12)


@pytest.mark.parametrize("name,typed,si", [
    ("se_stiffness", "1.5 N/mm", 1500.0), ("se_stiffness", "3 kN/m", 3000.0),
    ("pe_damping", "49 N*s/m", 49.0), ("pe_damping", "0.049 N*s/mm", 49.0),
    ("muscle_mass", "20 g", 0.020), ("twitch_tau1", "32.6 ms", 0.0326), ("release_time", "500ms", 0.5),
])
def test_other_units_convert_to_the_parameters_unit(name, typed, si):
    assert resolve({name: typed})[name] == pytest.approx(si, rel=1e-12)


@pytest.mark.parametrize("name,typed,needle", [
    ("pe_rest_length", "30 N", "does not convert to m"),
    ("pe_rest_length", "30 parsecs per fortnight", "does not convert to m"),
    ("pe_rest_length", "thirty mm", "is not a number with a unit"),
    ("pe_rest_length", "mm", "is not a number with a unit"),
    ("pe_rest_length", "1/0 m", "is not a number with a unit"),
    ("muscle_mass", "-20 g", "must be > 0"),
    ("reflex_velocity_gain", "4.3 Hz", "takes a bare number"),
])
def test_a_unit_that_does_not_fit_is_one_input_error(name, typed, needle):
    with pytest.raises(mp.InputError, match=needle) as info:
        resolve({name: typed})
    assert "\n" not in str(info.value)


def test_bare_numbers_are_still_the_parameters_own_unit_and_plausible_ones_are_quiet():
    assert resolve({"pe_rest_length": 0.03, "se_stiffness": "3000"}) == {
        **resolve(), "pe_rest_length": 0.03, "se_stiffness": 3000.0}
    assert all(implausible(p.name, p.value) is None for p in mp.THESIS)  # the thesis's own values
    assert implausible("pe_damping", 0) is None  # zero switches an element off: meant


def test_a_bare_number_outside_the_plausible_range_names_the_unit():
    assert BY_NAME["pe_rest_length"].plausible == (1e-5, 1.0)
    why = implausible("pe_rest_length", "30")
    assert "30 m" in why and "30mm" in why
    assert "N/m" in implausible("se_stiffness", 0.5)  # a stiffness below 1 N/m
    assert "603.5" in implausible("pe_rest_length", "3 furlongs")  # with a unit too: 3 x 201.168 m


def test_cli_set_takes_units_and_gives_the_same_run_as_si(tmp_path):
    out = tmp_path / "mm.parquet"
    r = _cli("run", "-m", "4", "-f", "100", "-T", "0.2", "--set", "pe_rest_length=30mm", "-s", "se_stiffness=3N/mm",
             "-o", out)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    df = pd.read_parquet(out)
    ref = mp.simulate(4, 100, 0.0, 0.2, {"pe_rest_length": 0.03, "se_stiffness": 3000.0})
    assert (df.se_force_N.to_numpy() == ref.se_force_N.to_numpy()).all()


def test_cli_warns_in_one_line_on_a_bare_implausible_number_and_strict_refuses_it(tmp_path):
    out = tmp_path / "x.parquet"
    r = _cli("run", "-m", "1", "-f", "100", "-T", "0.2", "--set", "pe_rest_length=30", "-o", out)
    assert r.returncode == 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: pe_rest_length=30 is read as 30 m"), r.stderr
    out.unlink()
    r = _cli("run", "-m", "1", "-f", "100", "-T", "0.2", "--set", "pe_rest_length=30", "--strict", "-o", out)
    _one_error_line(r, "outside its plausible range")
    assert not out.exists()


def test_configs_and_overrides_take_units_and_give_the_same_run_ids():
    base = {"name": "u", "models": 4, "frequencies": 100, "duration": 0.2}
    si = expand(config_from_dict({"sweep": dict(base, set={"pe_rest_length": [0.03, 0.035]})}))
    typed = expand(config_from_dict({"sweep": dict(base, set={"pe_rest_length": ["30mm", "3.5 cm"]})}))
    over = expand(config_from_dict({"sweep": base}, ["pe_rest_length=30mm,0.035m"]))
    assert [r.run_id for r in si] == [r.run_id for r in typed] == [r.run_id for r in over]
    with pytest.warns(ImplausibleValue, match="read as 30 m"):
        config_from_dict({"sweep": dict(base, set={"pe_rest_length": 30})})
    with warnings.catch_warnings():
        warnings.simplefilter("error", ImplausibleValue)  # what sweep --strict sets
        with pytest.raises(ConfigError, match="sweep.set.pe_rest_length.*plausible"):
            config_from_dict({"sweep": base}, ["pe_rest_length=30"])


# ----------------------------------------------------------------------------- CLI conventions


def test_version_and_completion():
    r = _cli("--version")
    assert r.returncode == 0 and r.stdout.strip().startswith(f"musclepipe {version('musclepipe')}")
    assert "--install-completion" in _cli("--help").stdout


def test_typed_options_show_their_choices_in_help():
    text = _cli("run", "--help").stdout
    assert "[1-9]" in text and "[20|40|60|80|100]" in text and "FLOAT" in text and "<str>" not in text


def test_the_thesis_frequencies_written_for_fast_start_up_are_the_relations():
    from musclepipe.cli.options import FREQUENCIES_HZ

    assert FREQUENCIES_HZ == mp.FREQUENCIES_HZ


@pytest.mark.parametrize("args,needle", [
    (["run", "-m", "1", "-f", "50", "-o", "x.parquet"], "the thesis gives fv/fl tables only at"),
    (["run", "-m", "0", "-f", "100", "-o", "x.parquet"], "model '0' is not one of 1-9"),
    (["run", "-m", "1", "-f", "100", "-d", "1", "-o", "x.parquet"], "run's duration is --duration / -T"),
    (["run", "-f", "100", "-o", "x.parquet"], "Missing option '--model'"),
    (["run", "-m", "1", "-f", "100", "-l", "2 tonnes", "-o", "x.parquet"], "load '2 tonnes' is not a number"),
    (["nosuch"], "No such command 'nosuch'"),
    (["export", "--run", "x", "--out", "x.mat"], "Missing option '--data'"),
])
def test_usage_errors_are_one_line_exit_2(tmp_path, args, needle):
    r = cli_in_process(*args, cwd=tmp_path)
    _one_error_line(r, needle)
    assert list(tmp_path.iterdir()) == []


def test_relations_files_may_still_bring_other_frequencies(tmp_path):
    rel = tmp_path / "r.toml"
    rel.write_text('[fv.50]\nvelocity_cm_s = [-50, 0, 50]\nfactor = [1.4, 1.0, 0.0]\n'
                   '[fl.50]\nratio = [0.5, 1.0, 1.5]\nfactor = [0.5, 1.0, 0.5]\n')
    out = tmp_path / "x.parquet"
    r = _cli("run", "-m", "4", "-f", "50", "-T", "0.1", "--relations", rel, "-o", out)
    assert r.returncode == 0, r.stderr
    assert f"wrote {out}" in r.stdout, r.stdout
    got = pd.read_parquet(out)
    want = mp.simulate(4, 50, duration=0.1, relations=str(rel))
    assert list(got.columns) == list(want.columns)
    assert np.array_equal(got.se_force_N.to_numpy(), want.se_force_N.to_numpy())  # the file's tables, bit for bit


@pytest.mark.parametrize("command", [["params"], ["models"]])
def test_tables_are_markdown_when_piped_and_rich_when_asked(command):
    piped = _cli(*command)
    assert piped.returncode == 0 and "\n|---|" in piped.stdout  # a pipe table a script can read
    drawn = _cli(*command, "--format", "rich")
    assert drawn.returncode == 0 and "┃" in drawn.stdout and "|---|" not in drawn.stdout


# ----------------------------------------------------------------------------- exports


def test_run_out_mat_reads_back_with_scipy_values_and_metadata(tmp_path):
    out = tmp_path / "m4.mat"
    r = _cli("run", "-m", "4", "-f", "100", "-l", "5", "-T", "0.2", "-s", "se_stiffness=3000", "-o", out)
    assert r.returncode == 0, r.stderr
    m = scipy.io.loadmat(out, simplify_cells=True)
    ref = mp.simulate(4, 100, 5.0, 0.2, {"se_stiffness": 3000})
    for col in ref.columns:
        assert np.array_equal(m[col], ref[col].to_numpy(), equal_nan=True), col  # float64, bit for bit
    meta = m["metadata"]
    assert meta["model"] == 4 and meta["load_N"] == 5.0 and meta["protocol"] == "free"
    assert meta["parameters"]["se_stiffness"] == 3000.0 and meta["overrides"]["se_stiffness"] == 3000.0
    assert meta["command"].endswith(str(out))
    assert scipy.io.loadmat(out)["time_s"].shape == (2001, 1)  # column vectors, as MATLAB expects


def test_run_out_csv_reads_back_exactly_with_its_metadata(tmp_path):
    from musclepipe.pipeline.export import read_csv

    out = tmp_path / "m4.csv"
    assert _cli("run", "-m", "4", "-f", "100", "-T", "0.2", "-o", out).returncode == 0
    assert out.read_text().splitlines()[1].startswith("time_s,")
    df = read_csv(out)
    ref = mp.simulate(4, 100, 0.0, 0.2)
    pd.testing.assert_frame_equal(df, ref, check_exact=True, check_dtype=False)
    assert df.attrs["musclepipe"]["model"] == 4 and pd.read_csv(out, comment="#").shape == ref.shape


def test_export_a_sweeps_run_and_refuse_a_summaries_only_one(tmp_path):
    data = tmp_path / "data"
    sweep = {"name": "ex", "models": 4, "frequencies": 100, "loads": [0.0, 5.0], "duration": 0.2}
    cfg = config_from_dict({"sweep": sweep})
    runs = expand(cfg)
    assert run_sweep(cfg, runs, data, jobs=1).ok
    out = tmp_path / "r.mat"
    r = _cli("export", "--data", data, "--run", runs[1].run_id[:6], "--out", out)
    assert r.returncode == 0, r.stderr
    m = scipy.io.loadmat(out, simplify_cells=True)
    ref = mp.simulate(4, 100, 5.0, 0.2)
    assert np.array_equal(m["se_force_N"], ref.se_force_N.to_numpy())
    assert m["run_id"] == runs[1].run_id and m["metadata"]["run_id"] == runs[1].run_id
    quiet = config_from_dict({"sweep": dict(sweep, name="quiet", loads=[2.0], output={"traces": False})})
    (q,) = expand(quiet)
    assert run_sweep(quiet, [q], data, jobs=1).ok
    _one_error_line(_cli("export", "-d", data, "--run", q.run_id, "-o", tmp_path / "q.mat"), "summary row only")
    _one_error_line(_cli("export", "-d", data, "--run", "ffff", "-o", tmp_path / "q.mat"), "no run 'ffff'")
    assert not (tmp_path / "q.mat").exists()


def test_progress_shows_on_a_terminal_only():
    import io

    from rich.console import Console

    from musclepipe.cli.progress import Steps, busy

    for tty in (True, False):
        buf = io.StringIO()
        console = Console(file=buf, force_terminal=tty, width=80)
        with Steps("figures", 2, console=console) as bar:
            bar.advance("Fig 5.1")
            bar.advance("Fig 5.2")
        with busy("tables: reading the runs", console=console):
            pass
        assert ("figures" in buf.getvalue()) is tty, buf.getvalue()
