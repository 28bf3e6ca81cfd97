"""The command line as a user runs it: `musclepipe run`, `params`, bad input (one line, exit 2), and
which heavy libraries `import musclepipe`, `--help` and light commands load (none: fast start)."""

import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from conftest import cli_in_process

import musclepipe as mp
from musclepipe.pipeline.io import read_metadata

def _run(*args):
    return cli_in_process(*args)


@pytest.mark.parametrize("args", [["nosuch"], ["run", "-m", "0", "-f", "100", "-o", "x.parquet"], ["run", "-f", "100"],
                                  ["models"], ["params", "--format", "csv"]])
def test_the_in_process_cli_is_the_console_script(tmp_path, args):
    """What the tests' cli_in_process gives is what the installed `musclepipe` prints and exits with."""
    exe = Path(sys.executable).with_name("musclepipe")
    real = subprocess.run([exe, *args], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    got = cli_in_process(*args, cwd=tmp_path)
    assert (got.returncode, got.stdout, got.stderr) == (real.returncode, real.stdout, real.stderr)
    assert list(tmp_path.iterdir()) == []

def test_run_writes_parquet_with_metadata(tmp_path):
    out = tmp_path / "m4.parquet"
    r = _run("run", "--model", "4", "--frequency", "100", "--load", "5", "--duration", "0.5",
             "--set", "se_stiffness=3000", "--out", str(out))
    assert r.returncode == 0, r.stderr
    table = pq.read_table(out)
    assert table.num_rows == 5001
    for col in ("time_s", "total_length_mm", "ce_length_mm", "ce_velocity_cm_s", "ce_velocity_filtered_cm_s",
                "se_force_N", "spindle_se_length_mm", "ia_rate_hz", "stimulus_frequency_hz"):
        assert col in table.column_names
    meta = read_metadata(out)
    assert meta["model"] == 4 and meta["protocol"] == "free" and meta["load_N"] == 5.0
    assert meta["parameters"]["se_stiffness"] == 3000.0 and meta["overrides"] == {"se_stiffness": 3000.0}
    assert len(meta["parameters"]) == len(mp.THESIS)
    df = table.to_pandas()
    ref = mp.simulate(4, 100, 5.0, 0.5, {"se_stiffness": 3000})
    assert (df.se_force_N.to_numpy() == ref.se_force_N.to_numpy()).all()  # same numbers, bit for bit


def test_run_defaults_to_thesis_duration(tmp_path):
    out = tmp_path / "m1.parquet"
    assert _run("run", "-m", "1", "-f", "60", "-o", str(out)).returncode == 0
    assert pq.read_metadata(out).num_rows == 10001  # Model 1: 1 s


def test_params_lists_every_parameter():
    r = _run("params")
    assert r.returncode == 0
    for p in mp.THESIS:
        assert p.name in r.stdout


@pytest.mark.parametrize("args,needle", [
    (["-m", "10", "-f", "100"], "model '10'"),
    (["-m", "x", "-f", "100"], "model 'x'"),
    (["-m", "1", "-f", "70"], "frequency '70'"),
    (["-m", "1", "-f", "abc"], "frequency 'abc'"),
    (["-m", "2", "-f", "100", "-l", "nan"], "load 'nan'"),
    (["-m", "2", "-f", "100", "-l", "inf"], "load 'inf'"),
    (["-m", "2", "-f", "100", "-l", "heavy"], "load 'heavy'"),
    (["-m", "1", "-f", "100", "-s", "muscle_mass=0"], "muscle_mass='0' must be > 0"),
    (["-m", "1", "-f", "100", "-s", "load_mass=-1"], "load_mass='-1' must be > 0"),
    (["-m", "1", "-f", "100", "-s", "se_stiffness=nan"], "se_stiffness='nan'"),
    (["-m", "1", "-f", "100", "-s", "pe_damping=soft"], "pe_damping='soft' is not a number"),
    (["-m", "1", "-f", "100", "-s", "muscle_mas=0.02"], "did you mean muscle_mass"),
    (["-m", "1", "-f", "100", "-s", "muscle_mass"], "is not NAME=VALUE"),
    (["-m", "1", "-f", "100", "-T", "0"], "duration '0' must be > 0"),
    (["-m", "1", "-f", "100", "--duration", "-1"], "duration '-1' must be > 0"),
])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, args, needle):
    out = tmp_path / "x.parquet"
    r = _run("run", *args, "-o", str(out))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_divergence_is_a_clear_error_and_writes_nothing(tmp_path):
    out = tmp_path / "x.parquet"
    r = _run("run", "-m", "1", "-f", "100", "-s", "pe_damping=500", "--substeps", "1", "-o", str(out))
    assert r.returncode == 1
    line = r.stderr.strip()
    assert "diverged" in line and "model 1" in line and "pe_damping=500" in line and "t=" in line
    assert not out.exists()


def test_existing_file_is_kept_on_bad_input(tmp_path):
    out = tmp_path / "keep.parquet"
    assert _run("run", "-m", "1", "-f", "100", "-T", "0.1", "-o", str(out)).returncode == 0
    before = out.read_bytes()
    assert _run("run", "-m", "1", "-f", "70", "-o", str(out)).returncode == 2
    assert out.read_bytes() == before


def test_api_bad_input():
    with pytest.raises(mp.InputError, match="one of 1-9"):
        mp.simulate(0, 100)
    with pytest.raises(mp.InputError, match="one of 20, 40"):
        mp.simulate(1, 50)
    with pytest.raises(mp.InputError, match="unknown parameter"):
        mp.simulate(1, 100, overrides={"kse": 1})
    with pytest.raises(mp.InputError, match="finite"):
        mp.simulate(2, 100, float("inf"))


def test_run_and_sweep_write_rerun_recordings_that_read_back(tmp_path):
    from musclepipe.analysis.recording import read_back

    rrd = tmp_path / "m4.rrd"
    r = _run("run", "-m", "4", "-f", "100", "-l", "5", "-T", "0.2", "-o", str(tmp_path / "m4.parquet"), "--rrd", str(rrd))
    assert r.returncode == 0, r.stderr
    df = pq.read_table(tmp_path / "m4.parquet").to_pandas()
    got = read_back(rrd)
    lengths = next(v for k, v in got.items() if k.endswith("/lengths"))
    assert lengths.shape[0] == len(df)
    assert (lengths[:, 0] == df.total_length_mm.to_numpy()).all()  # float64, bit for bit
    sw = tmp_path / "sweep.rrd"
    r = _run("sweep", "configs/thesis.toml", "models=1", "frequencies=100", "--data", str(tmp_path / "d"), "--rrd", str(sw))
    assert r.returncode == 0, r.stderr
    assert f"wrote {sw} (8 runs)" in r.stdout, r.stdout
    from musclepipe.pipeline.store import complete_ids, load_run

    recorded = read_back(sw)
    traces = {v[:, 0].tobytes() for k, v in recorded.items() if k.endswith("/lengths/total_length_mm")}
    runs = [load_run(tmp_path / "d", i) for i in complete_ids(tmp_path / "d")]
    assert len(runs) == 8 and len({k.split("/")[2] for k in recorded}) == 8
    assert traces == {run.total_length_mm.to_numpy()[::10].tobytes() for run in runs}  # every 10th sample, bit for bit


def test_view_refuses_a_missing_file_in_one_line(tmp_path):
    r = _run("view", str(tmp_path / "none.rrd"))
    assert r.returncode == 2 and r.stderr.strip().startswith("error: no recording")


@pytest.mark.slow
def test_compile_warms_every_kernel_variant():
    """One kernel per (fl, spindle): fv, the hard stop, the reflex and the end are run-time switches."""
    from musclepipe.numerics.warmup import variants

    assert [m for m, _ in variants()] == [1, 3, 5, 6]
    r = _run("compile", "--jobs", "2")
    assert r.returncode == 0, r.stderr
    assert "compiled 4 kernel variants (models 1, 3, 5, 6)" in r.stdout


HEAVY = ("numba", "pandas", "scipy", "pyarrow", "dask", "distributed", "matplotlib", "rerun")


def _heavy_modules_after(code: str) -> list[str]:
    """Which heavy libraries a fresh interpreter has imported after running ``code``."""
    probe = f"{code}\nimport sys\nprint('loaded:' + ','.join(m for m in {HEAVY!r} if m in sys.modules))"
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    (line,) = (ln for ln in r.stdout.splitlines() if ln.startswith("loaded:"))
    return [m for m in line.removeprefix("loaded:").split(",") if m]


@pytest.mark.parametrize("code", [
    "import musclepipe",
    "import musclepipe as mp; mp.MODELS[4], mp.THESIS, mp.InputError, mp.__version__",
    "from musclepipe.cli.main import app\ntry:\n    app(['--help'])\nexcept SystemExit:\n    pass",
    "from musclepipe.cli.main import app\ntry:\n    app(['models'])\nexcept SystemExit:\n    pass",
])
def test_import_help_and_light_commands_load_no_heavy_library(code):
    assert _heavy_modules_after(code) == []


def test_the_heavy_libraries_load_on_first_use_of_the_simulator():
    assert "numba" in _heavy_modules_after("import musclepipe as mp; mp.simulate")
    # pandas with the first frame; a summary from the kernel's arrays needs none
    assert "pandas" in _heavy_modules_after("import musclepipe as mp; mp.simulate(4, 100, duration=0.01)")
    summary = ("from musclepipe.numerics.batch_summary import summarize_batch\nfrom musclepipe import RunSpec\n"
               "assert summarize_batch(4, [RunSpec(100)], 0.2)[0].row is not None")
    assert "pandas" not in _heavy_modules_after(summary)


def test_lazy_package_keeps_its_public_names():
    import importlib

    names = set(mp.__all__)
    assert {"simulate", "simulate_batch", "sweep", "plot", "MODELS", "THESIS", "saturation_point"} <= names
    assert names <= set(mp._EXPORTS) <= set(dir(mp))  # the classes (RunSpec, ...) are attributes too
    for name in mp._EXPORTS:
        module = importlib.import_module(mp._EXPORTS[name])
        assert getattr(mp, name) is getattr(module, name), name
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        mp.simulat
    star: dict = {}
    exec("from musclepipe import *", star)
    assert names <= set(star)
