"""Sweep configs, Hydra-style overrides and expansion (no simulation here)."""

from __future__ import annotations

import importlib
import json
import math
import os
import random
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from musclepipe.cli.main import app
from musclepipe.cli.tabular import markdown_rows
from musclepipe.model.relations import FREQUENCIES_HZ
from musclepipe.pipeline import (
    ConfigError,
    config_from_dict,
    expand,
    load_config,
)

ROOT = Path(__file__).resolve().parents[1]
expand_mod = importlib.import_module("musclepipe.pipeline.expand")


def cfg(**sweep):
    return config_from_dict({"sweep": sweep})


# ----------------------------------------------------------------------------- overrides


def test_overrides_apply_to_sweep_and_every_grid_that_sets_the_key():
    raw = {"sweep": {"models": 4, "frequencies": [20, 100], "loads": [0.0],
                     "grid": [{"label": "a"}, {"label": "b", "loads": [1.0, 2.0], "set": {"pe_damping": 60}}]}}
    c = config_from_dict(raw, ["loads=5", "pe_damping=70", "frequencies=100"])
    assert [g.loads for g in c.grids] == [(5.0,), (5.0,)]
    assert [g.frequencies for g in c.grids] == [(100,), (100,)]
    assert c.grids[1].params == (("pe_damping", (70.0,)),)
    assert c.grids[0].params == (("pe_damping", (70.0,)),)  # [sweep.set] gets it, grid a inherits
    c2 = config_from_dict(raw, ["~set.pe_damping"])
    assert c2.grids[1].params == ()
    assert raw["sweep"]["grid"][1]["set"] == {"pe_damping": 60}  # the input is not modified


def test_models_and_frequencies_overrides_select_within_grids_that_set_them():
    full = expand(load_config(ROOT / "configs" / "thesis.toml"))
    m9 = expand(load_config(ROOT / "configs" / "thesis.toml", ["models=9"]))
    assert [r.run_id for r in m9] == [r.run_id for r in full if r.model == 9]
    qr = expand(load_config(ROOT / "configs" / "quick-release.toml", ["frequencies=100,80", "loads=range(0,2,0.5)"]))
    assert len(qr) == 2 * 2 * 4  # the thesis and the wide protocol's grid at each frequency, 4 loads each
    for r in qr:  # each run keeps the label of its own grid
        protocol = "wide" if "ce_initial_length" in dict(r.overrides) else "thesis"
        assert len(r.labels) == 1 and r.labels[0].startswith(f"quick release, {protocol} protocol, {r.frequency} Hz")
    with pytest.raises(ConfigError, match="select no grid"):
        load_config(ROOT / "configs" / "thesis.toml", ["models=6", "frequencies=20"])


def test_delete_restores_the_thesis_duration():
    c = config_from_dict({"sweep": {"models": [2, 4], "frequencies": 100, "duration": 0.5}}, ["~duration"])
    assert sorted({r.duration for r in expand(c)}) == [1.0, 2.0]  # Model 2: 1 s, Model 4: 2 s


# ----------------------------------------------------------------------------- expansion


def test_example_config_expands_as_documented():
    c = load_config(ROOT / "configs" / "example.toml")
    runs = expand(c)
    assert len(runs) == 2 * 5 * 3 * 2
    assert {r.model for r in runs} == {2, 4} and {r.duration for r in runs} == {2.0}
    assert {dict(r.overrides)["se_stiffness"] for r in runs} == {1500.0, 3000.0}


def test_range_tables_exclude_stop_with_step_and_include_both_ends_with_num():
    # step: Python's range / numpy.arange (the stop excluded), as range() in an override
    assert cfg(models=4, frequencies=100, loads={"start": 0, "stop": 10, "step": 0.5}).grids[0].loads == tuple(
        i * 0.5 for i in range(20))
    assert cfg(models=4, frequencies=100, loads={"start": 0, "stop": 1.0, "step": 0.3}).grids[0].loads == (
        0.0, 0.3, 0.6, 0.9)
    # num: numpy.linspace (both ends included)
    assert cfg(models=4, frequencies=100, loads={"start": 0, "stop": 7.77, "num": 4}).grids[0].loads == (
        0.0, 2.59, 5.18, 7.77)
    assert cfg(models=4, frequencies={"start": 20, "stop": 101, "step": 20}).grids[0].frequencies == (20, 40, 60, 80, 100)
    assert cfg(models=4, frequencies={"start": 20, "stop": 100, "step": 20}).grids[0].frequencies == (20, 40, 60, 80)


def test_model4_1000_config_is_the_1000_runs_of_loads_0_to_19_9():
    runs = expand(load_config(ROOT / "configs" / "model4-1000.toml"))
    listed = expand(cfg(name="model4-1000", models=4, frequencies=[20, 40, 60, 80, 100],
                        loads=[i / 10 for i in range(200)], duration=2.0))
    assert len(runs) == 1000 and max(r.load for r in runs) == 19.9
    assert [r.run_id for r in runs] == [r.run_id for r in listed]


def test_quick_release_config_holds_both_protocols_up_to_0_95_of_table_5_5():
    """The quick-release analysis's runs: per frequency the thesis protocol (ef = 0 and 7 loads up
    to 0.95 Fmax) and the wide protocol (ef = 0 and 12 loads, hold length set)."""
    runs = expand(load_config(ROOT / "configs" / "quick-release.toml"))
    top, count = {}, {}
    for r in runs:
        assert r.model == 9 and r.duration == 2.0
        protocol = "wide" if "ce_initial_length" in dict(r.overrides) else "thesis"
        count[r.frequency, protocol] = count.get((r.frequency, protocol), 0) + 1
        if protocol == "thesis":
            top[r.frequency] = max(top.get(r.frequency, 0.0), r.load)
    table_5_5 = {100: 7.77, 80: 6.08, 60: 3.69, 40: 1.38, 20: 0.18}
    assert top.keys() == table_5_5.keys()
    assert all(abs(top[f] / table_5_5[f] - 0.95) < 0.02 for f in top), top
    assert set(count.values()) == {8, 13} and len(runs) == 5 * (8 + 13)


def test_thesis_config_covers_chapter_5():
    runs = expand(load_config(ROOT / "configs" / "thesis.toml"))
    have = {(r.model, r.frequency, r.load, r.duration, r.twitch, r.reflex_phase, r.overrides) for r in runs}
    for m in (1, 5):  # Tables 5.1-5.4
        for f in FREQUENCIES_HZ:
            assert (m, f, 0.0, 1.0, False, "product", ()) in have
    for f in FREQUENCIES_HZ:
        assert (2, f, 0.0, 5.0, False, "product", ()) in have  # Fig 5.19
        for phase in ("product", "integrated"):  # Figs 5.29-5.33, 5.37-5.39 in both forms
            assert (7, f, 5.0, 2.0, False, phase, ()) in have
            assert (7, f, 25.0, 2.0, False, phase, ()) in have
    assert (1, 100, 0.0, 1.0, True, "product", (("pe_damping", 500.0),)) in have  # Figs 5.9-5.10
    assert (1, 100, 0.0, 1.0, False, "product", (("pe_rest_length", 0.03),)) in have  # Figs 5.5-5.6
    assert (4, 100, 20.0, 2.0, False, "product", ()) in have  # Fig 5.28
    assert (8, 40, 10.0, 2.0, False, "product", ()) in have  # Figs 5.45-5.47
    qr = {r.run_id for r in expand(load_config(ROOT / "configs" / "quick-release.toml"))
          if r.load == 0.0 and "ce_initial_length" not in dict(r.overrides)}
    assert len(qr) == 5 and qr <= {r.run_id for r in runs}  # the thesis protocol's holds are shared
    assert len({r.model for r in runs}) == 9


def test_equivalent_configs_share_ids():
    a = expand(cfg(models=4, frequencies=100, loads=[1.0]))
    b = expand(cfg(models=4, frequencies=[100.0], loads=1, duration=2.0, end="free", substeps=1,
                   set={"se_stiffness": 1500.0}))
    assert [r.run_id for r in a] == [r.run_id for r in b]
    c = expand(cfg(models=4, frequencies=100, loads=[1.0], set={"se_stiffness": 1500.5}))
    assert c[0].run_id != a[0].run_id


def test_simulator_version_is_part_of_the_id(monkeypatch):
    before = expand(cfg(models=4, frequencies=100))[0].run_id
    monkeypatch.setattr(expand_mod, "SIMULATOR_VERSION", "999")
    assert expand(cfg(models=4, frequencies=100))[0].run_id != before


def test_output_options_are_part_of_the_id():
    a = expand(cfg(models=4, frequencies=100))[0].run_id
    b = expand(cfg(models=4, frequencies=100, output={"every": 10}))[0].run_id
    c = expand(cfg(models=4, frequencies=100, output={"precision": "float32"}))[0].run_id
    assert len({a, b, c}) == 3


def test_the_energy_option_is_not_part_of_the_id():
    """``energy = false`` drops a summary's bookkeeping, not a sample: the same runs."""
    a = expand(cfg(models=4, frequencies=[20, 100], output={"traces": False}))
    b = expand(cfg(models=4, frequencies=[20, 100], output={"traces": False, "energy": False}))
    assert [r.run_id for r in a] == [r.run_id for r in b] and b[0].output.energy is False and a[0].output.energy


def test_grids_are_deduplicated_and_labels_merged():
    c = cfg(frequencies=100, grid=[{"models": 4, "label": "x"}, {"models": [4, 3], "label": "y"}])
    runs = expand(c)
    assert [(r.model, r.labels) for r in runs] == [(4, ("x", "y")), (3, ("y",))]


# ----------------------------------------------------------------------------- properties

_SAFE_PARAMS = {  # name -> strategy of valid values
    "se_stiffness": st.integers(100, 5000).map(float),
    "pe_damping": st.integers(0, 600).map(float),
    "muscle_mass": st.integers(1, 400).map(lambda g: g / 1000),
    "release_time": st.integers(0, 20).map(lambda d: d / 10),
    "filter_taps": st.integers(1, 800),
}


@st.composite
def sweep_dicts(draw):
    d = {
        "models": draw(st.lists(st.integers(1, 9), min_size=1, max_size=3, unique=True)),
        "frequencies": draw(st.lists(st.sampled_from(FREQUENCIES_HZ), min_size=1, max_size=3, unique=True)),
        "loads": draw(st.lists(st.integers(-300, 300).map(lambda i: i / 10), min_size=1, max_size=4, unique=True)),
    }
    if draw(st.booleans()):
        d["duration"] = draw(st.lists(st.integers(1, 30).map(lambda i: i / 10), min_size=1, max_size=2, unique=True))
    if draw(st.booleans()):
        d["twitch"] = draw(st.sampled_from([False, True, [False, True]]))
    if draw(st.booleans()):
        d["reflex_phase"] = draw(st.sampled_from(["product", ["product", "integrated"]]))
    names = draw(st.lists(st.sampled_from(sorted(_SAFE_PARAMS)), max_size=3, unique=True))
    if names:
        d["set"] = {n: draw(st.lists(_SAFE_PARAMS[n], min_size=1, max_size=3, unique=True)) for n in names}
    return d


def _axis_len(v) -> int:
    return len(v) if isinstance(v, list) else 1


def _shuffled(d: dict, rng: random.Random) -> dict:
    items = list(d.items())
    rng.shuffle(items)
    return {k: (_shuffled(v, rng) if isinstance(v, dict) else v) for k, v in items}


def _toml(d: dict) -> str:
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)
    lines = ["[sweep]"] + [f"{k} = {val(v)}" for k, v in d.items() if k != "set"]
    if "set" in d:
        lines += ["[sweep.set]"] + [f"{k} = {val(v)}" for k, v in d["set"].items()]
    return "\n".join(lines) + "\n"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sweep_dicts(), st.randoms(use_true_random=False))
def test_expansion_size_uniqueness_and_key_order(d, rng):
    runs = expand(config_from_dict({"sweep": d}))
    expected = math.prod(_axis_len(d.get(k, 0)) for k in ("models", "frequencies", "loads", "duration",
                                                            "twitch", "reflex_phase"))
    expected *= math.prod(len(v) for v in d.get("set", {}).values())
    assert len(runs) == expected
    ids = [r.run_id for r in runs]
    assert len(set(ids)) == len(ids)
    # the same sweep with its keys (and its axes' values) in another order: the same ids
    d2 = _shuffled(d, rng)
    for k, v in list(d2.items()):
        if isinstance(v, list):
            d2[k] = rng.sample(v, len(v))
    assert sorted(r.run_id for r in expand(config_from_dict({"sweep": d2}))) == sorted(ids)


_IDS_SCRIPT = textwrap.dedent("""
    import json, sys, tempfile, pathlib
    from musclepipe.pipeline import expand, load_config
    out = []
    for text in json.load(sys.stdin):
        p = pathlib.Path(tempfile.mkdtemp()) / "c.toml"
        p.write_text(text)
        out.append([r.run_id for r in expand(load_config(p))])
    json.dump(out, sys.stdout)
""")


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(sweep_dicts(), min_size=4, max_size=8))
def test_ids_are_stable_across_processes(tmp_path_factory, dicts):
    texts = [_toml(d) for d in dicts]
    here = []
    for t in texts:
        p = tmp_path_factory.mktemp("c") / "c.toml"
        p.write_text(t)
        here.append([r.run_id for r in expand(load_config(p))])
    env = dict(os.environ, PYTHONHASHSEED=str(random.randint(1, 10**6)))
    out = subprocess.run([sys.executable, "-c", _IDS_SCRIPT], input=json.dumps(texts), capture_output=True,
                         text=True, env=env, check=True)
    assert json.loads(out.stdout) == here


# ----------------------------------------------------------------------------- bad configs

BAD = [
    ("malformed.toml", "[sweep\nmodels = [4]\n", "malformed TOML"),
    ("unknown-key.toml", "[sweep]\nmodels = [4]\nfrequency = [100]\n", "unknown key sweep.frequency; did you mean frequencies"),
    ("top-level.toml", "[sweeps]\nmodels = [4]\n", "unknown top-level key 'sweeps'"),
    ("param-in-sweep.toml", "[sweep]\nmodels = 4\nfrequencies = 100\nse_stiffness = 3000\n", "parameters go in [sweep.set]"),
    ("wrong-type-loads.toml", "[sweep]\nmodels = [4]\nfrequencies = [100]\nloads = \"1.0\"\n", "sweep.loads: expected a number (N), got string '1.0'"),
    ("wrong-type-models.toml", "[sweep]\nmodels = [\"4\"]\nfrequencies = [100]\n", "sweep.models[0]: expected a model number 1-9, got string '4'"),
    ("wrong-type-twitch.toml", "[sweep]\nmodels = 4\nfrequencies = 100\ntwitch = 1\n", "sweep.twitch: expected true or false"),
    ("wrong-type-set.toml", "[sweep]\nmodels = 4\nfrequencies = 100\nset = 3\n", "sweep.set must be a table"),
    ("unknown-model.toml", "[sweep]\nmodels = [4, 10]\nfrequencies = [100]\n", "sweep.models[1]: model 10 is not one of 1-9"),
    ("unknown-param.toml", "[sweep]\nmodels = [4]\nfrequencies = [100]\n[sweep.set]\nse_stifness = 3000\n", "unknown parameter 'se_stifness'; did you mean se_stiffness"),
    ("bad-frequency.toml", "[sweep]\nmodels = [4]\nfrequencies = [50]\n", "sweep.frequencies[0]: frequency 50 Hz is not one of"),
    ("empty-axis.toml", "[sweep]\nmodels = [4]\nfrequencies = [100]\nloads = []\n", "sweep.loads is empty"),
    ("empty-set-axis.toml", "[sweep]\nmodels = [4]\nfrequencies = [100]\n[sweep.set]\npe_damping = []\n", "sweep.set.pe_damping is empty"),
    ("nan-load.toml", "[sweep]\nmodels = [4]\nfrequencies = [100]\nloads = [1.0, nan]\n", "sweep.loads[1]: load nan must be a finite number"),
    ("inf-param.toml", "[sweep]\nmodels = [4]\nfrequencies = [100]\n[sweep.set]\nse_stiffness = inf\n", "parameter se_stiffness=inf must be a finite number"),
    ("inf-duration.toml", "[sweep]\nmodels = [4]\nfrequencies = [100]\nduration = -inf\n", "duration -inf must be a finite number"),
    ("negative-mass.toml", "[sweep]\nmodels = [4]\nfrequencies = [100]\n[sweep.set]\nmuscle_mass = [0.02, -1]\n", "sweep.set.muscle_mass[1]: parameter muscle_mass=-1 must be > 0"),
    ("duplicate.toml", "[sweep]\nmodels = [4]\nfrequencies = [100]\nloads = [1, 1.0]\n", "sweep.loads has the value 1.0 twice"),
    ("no-models.toml", "[sweep]\nfrequencies = [100]\n", "no models"),
    ("bad-range.toml", "[sweep]\nmodels = 4\nfrequencies = 100\nloads = {start = 0, stop = 1}\n", "exactly one of 'step' or 'num'"),
    ("empty-range.toml", "[sweep]\nmodels = 4\nfrequencies = 100\nloads = {start = 1, stop = 0, step = 0.5}\n", "is empty"),
    ("bad-end.toml", "[sweep]\nmodels = 4\nfrequencies = 100\nend = \"loose\"\n", "end 'loose' is not one of fixed, free, held-then-free"),
    ("bad-output.toml", "[sweep]\nmodels = 4\nfrequencies = 100\n[sweep.output]\nevery = 0\n", "sweep.output.every = 0 must be"),
    ("bad-column.toml", "[sweep]\nmodels = 4\nfrequencies = 100\n[sweep.output]\ncolumns = [\"se_force\"]\n", "unknown column 'se_force'; did you mean se_force_N"),
    ("bad-energy.toml", "[sweep]\nmodels = 4\nfrequencies = 100\n[sweep.output]\ntraces = false\nenergy = 0\n", "sweep.output.energy = 0 must be true or false"),
    ("energy-traced.toml", "[sweep]\nmodels = 4\nfrequencies = 100\n[sweep.output]\nenergy = false\n", "energy = false is for summaries only"),
    ("bad-name.toml", "[sweep]\nname = \"a b\"\nmodels = 4\nfrequencies = 100\n", "sweep.name = 'a b' must be"),
    ("grid-unknown.toml", "[sweep]\nfrequencies = 100\n[[sweep.grid]]\nmodels = 4\nlaods = 1\n", "unknown key sweep.grid[0].laods; did you mean loads"),
]


def _one_line_error(result, needle):
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ") and needle in lines[0], lines[0]
    assert "Traceback" not in result.output


@pytest.mark.parametrize("name, text, needle", BAD, ids=[b[0] for b in BAD])
def test_bad_config_one_line_exit_2_nothing_written(tmp_path, name, text, needle):
    p = tmp_path / name
    p.write_text(text)
    data = tmp_path / "data"
    result = CliRunner().invoke(app, ["sweep", str(p), "--data", str(data)])
    _one_line_error(result, needle)
    assert str(p) in result.stderr or name == "x"
    assert not data.exists()


BAD_OVERRIDES = [
    (["models=1,,4"], "override 'models=1,,4' does not parse: extraneous input ','"),
    (["frequencies=range(20,)"], "override 'frequencies=range(20,)' does not parse"),
    (["models"], "is not KEY=VALUE"),
    (["modles=4"], "unknown key 'modles'; did you mean models"),
    (["set.se_stifness=1"], "unknown parameter 'se_stifness'"),
    (["loads=nan"], "load nan must be a finite number"),
    (["models=0"], "model 0 is not one of 1-9"),
    (["frequencies=range(20,101,20)", "loads=[]"], "sweep.loads is empty"),
    (["grid.0.loads=1"], "grid entries cannot be addressed"),
]


@pytest.mark.parametrize("overrides, needle", BAD_OVERRIDES, ids=[" ".join(o) for o, _ in BAD_OVERRIDES])
def test_bad_overrides_one_line_exit_2_nothing_written(tmp_path, overrides, needle):
    data = tmp_path / "data"
    result = CliRunner().invoke(app, ["sweep", str(ROOT / "configs" / "example.toml"), *overrides, "--data", str(data)])
    _one_line_error(result, needle)
    assert not data.exists()


@pytest.mark.parametrize("args, needle", [
    (["--jobs", "0"], "--jobs '0' must be >= 1"),
    (["--jobs", "two"], "--jobs 'two' is not a whole number"),
    (["--dask-local", "2", "--scheduler", "tcp://127.0.0.1:1"], "exclude each other"),
    (["--scheduler", "127.0.0.1"], "is not an address"),
])
def test_bad_options_one_line_exit_2(tmp_path, args, needle):
    data = tmp_path / "data"
    result = CliRunner().invoke(app, ["sweep", str(ROOT / "configs" / "example.toml"), "--data", str(data), *args])
    _one_line_error(result, needle)
    assert not data.exists()


def test_missing_file_and_missing_data_option(tmp_path):
    r = CliRunner().invoke(app, ["sweep", str(tmp_path / "nope.toml"), "--data", str(tmp_path / "d")])
    _one_line_error(r, "not found")
    r = CliRunner().invoke(app, ["sweep", str(ROOT / "configs" / "example.toml")])
    _one_line_error(r, "--data DIR is required")
    assert list(tmp_path.iterdir()) == []


def test_bad_config_in_a_real_process_prints_no_traceback(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[sweep]\nmodels = [4]\nfrequencies = [100]\nloads = [nan]\n")
    for args in ([str(p)], [str(tmp_path / "missing.toml")], [str(p), "loads=1,,2"]):
        r = subprocess.run([sys.executable, "-m", "musclepipe.cli.main", "sweep", *args, "--data", str(tmp_path / "d")],
                           capture_output=True, text=True)
        assert r.returncode == 2 and r.stdout == ""
        assert len(r.stderr.strip().splitlines()) == 1 and r.stderr.startswith("error: "), r.stderr
    assert not (tmp_path / "d").exists()


def test_dry_run_lists_runs_and_writes_nothing(tmp_path):
    data = tmp_path / "data"
    r = CliRunner().invoke(app, ["sweep", str(ROOT / "configs" / "example.toml"), "models=4", "frequencies=100",
                                 "--dry-run", "--data", str(data)])
    assert r.exit_code == 0, r.output
    lines = r.stdout.strip().splitlines()
    assert lines[0].startswith("## sweep example: 6 runs") and "6 to run" in lines[0]  # Markdown when piped
    rows = markdown_rows(r.stdout)
    assert len(rows) == 6 and all(row[1] == "todo" for row in rows)
    assert "model=4 f=100Hz load=2N T=2s se_stiffness=3000" in r.stdout
    assert not data.exists()


def test_output_column_names_match_what_simulate_returns():
    import musclepipe as mp
    from musclepipe.pipeline.config import FRAME_COLUMNS

    # every column a run can have (the activation part's with an excitation)
    assert tuple(mp.simulate(4, 100, 0.0, 0.001, excitation=0.0).columns) == FRAME_COLUMNS
    assert FRAME_COLUMNS[0] == "time_s" and len(FRAME_COLUMNS) == 21
