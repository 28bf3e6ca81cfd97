"""A rig's own export read by ``musclepipe identify`` (musclepipe/studies/identify/rigfile.py):
other names, units in the headers, separators, file formats, a release time found in the traces,
and one-line errors naming the file, the column and the row."""

import re

import numpy as np
import pandas as pd
import pytest
from conftest import cli_in_process

from musclepipe.errors import InputError
from musclepipe.studies.identify.rigfile import detect_release, parse_map
from musclepipe.studies.identify.synthetic import hidden_muscle, thesis_trials
from musclepipe.studies.identify.trials import from_frame, read_rig, read_trials, to_frame


@pytest.fixture(scope="module")
def recorded():
    """A hidden muscle's thesis-protocol trials (three loads and one that lengthens it, 1.5 Fmax),
    1 um and 1 % noise, 1 kHz, 0.35 ms off the solver's grid, released at 1 s."""
    rng = np.random.default_rng(21)
    return thesis_trials(hidden_muscle(rng), rng, fractions=(0.05, 0.5, 0.95, 1.5))


def _rig(trials) -> pd.DataFrame:
    """The trials as a rig exports them: its own names, mN, ms, um, no release or frequency column."""
    df = to_frame(trials)
    return pd.DataFrame({"Sweep": df.trial, "Load (mN)": df.load_N * 1e3, "Time (ms)": df.time_s * 1e3,
                         "Length [um]": df.total_length_mm * 1e3, "Force (mN)": df.force_N * 1e3})


def test_release_detected_within_1_ms(recorded):
    for t in recorded:
        assert abs(detect_release(t.time_s, t.length_mm) - t.release_time_s) <= 1e-3, t.load_N


@pytest.mark.parametrize("write", [
    lambda df, p: df.to_csv(p.with_suffix(".csv"), sep=";", decimal=",", index=False),
    lambda df, p: df.to_csv(p.with_suffix(".tsv"), sep="\t", index=False),
    lambda df, p: df.rename(columns=lambda c: c.replace(" ", "")).to_csv(p.with_suffix(".txt"), sep=" ", index=False),
    lambda df, p: df.to_parquet(p.with_suffix(".parquet")),
    lambda df, p: __import__("scipy.io").io.savemat(p.with_suffix(".mat"), {
        "Sweep": df.Sweep.to_numpy(), "Load_mN": df["Load (mN)"].to_numpy(), "t_ms": df["Time (ms)"].to_numpy(),
        "Length_um": df["Length [um]"].to_numpy(), "Force_mN": df["Force (mN)"].to_numpy()}),
], ids=["semicolon-decimal-comma", "tab", "whitespace", "parquet", "mat"])
def test_rig_files_read_and_converted(recorded, tmp_path, write):
    write(_rig(recorded), tmp_path / "rig")
    path = next(tmp_path.glob("rig.*"))
    mapping = ({"load_N": "Load_mN", "time_s": "t_ms", "total_length_mm": "Length_um", "force_N": "Force_mN"}
               if path.suffix == ".mat" else {})
    if path.suffix == ".mat":  # a .mat has no units in its names: converted by the caller's --map alone
        with pytest.raises(InputError, match="no frequency column"):
            read_rig(path, mapping)
        return
    back, found = read_rig(path, mapping, frequency=100)
    assert [t.name for t in back] == [t.name for t in recorded]
    for a, b in zip(back, recorded):
        assert a.frequency_hz == 100 and a.load_N == pytest.approx(b.load_N, rel=1e-12)
        assert np.allclose(a.time_s, b.time_s, rtol=0, atol=1e-12)
        assert np.allclose(a.length_mm, b.length_mm, rtol=0, atol=1e-10)
        assert np.allclose(a.force_N, b.force_N, rtol=0, atol=1e-12)
        assert abs(found[a.name] - b.release_time_s) <= 1e-3 and a.release_time_s == found[a.name]


def test_mat_with_map_and_units_by_header(recorded, tmp_path):
    """A .mat file's variables mapped with --map; ms/um/mN converted when the mapped name is a header with a unit."""
    import scipy.io

    df = _rig(recorded)
    scipy.io.savemat(tmp_path / "rig.mat", {"sweep": df.Sweep.to_numpy(), "load": df["Load (mN)"].to_numpy() / 1e3,
                                            "t": df["Time (ms)"].to_numpy() / 1e3,
                                            "L": df["Length [um]"].to_numpy() / 1e3,
                                            "F": df["Force (mN)"].to_numpy() / 1e3, "f": np.full(len(df), 100.0)})
    mapping = parse_map(["trial=sweep", "load_N=load", "time_s=t", "total_length_mm=L", "force_N=F",
                         "frequency_hz=f"])
    back = read_trials(tmp_path / "rig.mat", mapping)
    assert np.allclose(back[2].force_N, recorded[2].force_N, atol=1e-12)


def test_plain_trials_file_unchanged(recorded, tmp_path):
    """Our own TRIALS columns: read as before, the release time taken from the file."""
    to_frame(recorded).to_csv(tmp_path / "t.csv", index=False)
    back, found = read_rig(tmp_path / "t.csv")
    assert found == {}
    direct = from_frame(to_frame(recorded))
    assert all(np.array_equal(a.force_N, b.force_N) and a.release_time_s == b.release_time_s
               for a, b in zip(back, direct))


def _bad(tmp_path, text, name="rig.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, mapping, words", [
    ("trial;time (ms);length [um];force (mN);load (N);frequency_hz\na;0;1;2;x;100\n", {},
     "column 'load (N)', row 1: 'x' is not a number"),
    ("trial,time (blorbs),length [um],force (mN),load_N,frequency_hz\na,0,1,2,3,100\n", {},
     "column 'time (blorbs)': unit 'blorbs' is not a unit of s"),
    ("trial,time (kg),length [um],force (mN),load_N,frequency_hz\na,0,1,2,3,100\n", {},
     "column 'time (kg)': unit 'kg' is not a unit of s"),
    ("trial,time_s,length [um],force (mN),load_N\na,0,1,2,3\n", {}, "no frequency column"),
    ("trial,time_s,length [um],force (mN)\na,0,1,2\n", {"frequency_hz": "f"}, "--map frequency_hz=f: no column 'f'"),
    ("trial,time_s,length [um],force (mN),frequency_hz\na,0,1,2,100\n", {}, "missing column(s) load_N"),
])
def test_rig_errors_one_line(tmp_path, text, mapping, words):
    p = _bad(tmp_path, text)
    with pytest.raises(InputError, match=re.escape(words)) as e:
        read_rig(p, mapping)
    assert "\n" not in str(e.value) and str(p) in str(e.value)


@pytest.mark.parametrize("item, words", [("force_N", "expected OURS=THEIRS"), ("weight=Force", "'weight' is not one of")])
def test_bad_map_one_line(item, words):
    with pytest.raises(InputError, match=re.escape(words)):
        parse_map([item])


def test_cli_rig_error_exit_2(tmp_path):
    p = _bad(tmp_path, "trial,time_s,length [um],force (mN),load_N\na,0,1,2,3\n")
    r = cli_in_process("identify", str(p), "--out", str(tmp_path / "o"), "--map", "force_N=force")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "no frequency column" in lines[0], r.stderr
    assert not (tmp_path / "o").exists()
