"""`musclepipe identify` (issue 13): fv and the muscle's parameters from noisy quick-release trials,
tested on hidden muscles the estimator is not given (it gets plain arrays: time, length, force
and each trial's protocol).  The 20-seed coverage study is `python benchmarks/identify_coverage.py`
(docs/identify.md); here two seeds with 3-sigma intervals, and a structure mismatch."""

import re
from concurrent.futures import ThreadPoolExecutor
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import musclepipe as mp
from musclepipe.model.relations import THESIS_RELATIONS, Relations
from musclepipe.numerics.solve import RunSpec, simulate_batch
from musclepipe.errors import InputError
from musclepipe.studies.identify import identify, read_trials
from musclepipe.studies.identify.fit import Z95
from musclepipe.studies.identify.outputs import write_outputs
from musclepipe.studies.identify.synthetic import hidden_muscle, thesis_trials
from musclepipe.studies.identify.trials import Trial, to_frame

CLI = [sys.executable, "-m", "musclepipe.cli.main"]


def _cli(*args):
    return subprocess.run([*CLI, "identify", *args], capture_output=True, text=True, timeout=300)


def test_run_relations_per_run_match_separate_calls():
    """RunSpec.relations: a batch of runs with their own fv tables gives each run's numbers, bit
    for bit, as a call with that table for all (what the identify Jacobian relies on)."""
    x, y = THESIS_RELATIONS.fv[100]
    other = Relations(fv={100: (x, tuple(v * 0.9 for v in y))}, fl={100: THESIS_RELATIONS.fl[100]}, source="t")
    batch = simulate_batch(9, [RunSpec(100, 2.0), RunSpec(100, 2.0, {}, other)], duration=1.1,
                           columns=["se_force_N"])
    alone = mp.simulate(9, 100, 2.0, 1.1, columns=["se_force_N"], relations=other)
    thesis = mp.simulate(9, 100, 2.0, 1.1, columns=["se_force_N"])
    assert np.array_equal(batch[1].frame.se_force_N.to_numpy(), alone.se_force_N.to_numpy())
    assert np.array_equal(batch[0].frame.se_force_N.to_numpy(), thesis.se_force_N.to_numpy())
    assert not np.array_equal(alone.se_force_N.to_numpy(), thesis.se_force_N.to_numpy())


def _trials_csv(tmp_path, n=3, **change):
    t = np.arange(0, 1.2, 1e-3)
    rows = []
    for j in range(n):
        rows.append(pd.DataFrame({"trial": j, "frequency_hz": 100, "load_N": 1.0 + j, "release_time_s": 1.0,
                                  "time_s": t, "total_length_mm": 50.0 + 0 * t, "force_N": np.sin(t)}))
    df = pd.concat(rows, ignore_index=True)
    for k, f in change.items():
        df = f(df)
    p = tmp_path / "trials.csv"
    df.to_csv(p, index=False)
    return p


def _set(col, row, value):
    def f(df):
        df.loc[row, col] = value
        return df
    return f


@pytest.mark.parametrize("change, words", [
    ({"drop": lambda df: df.drop(columns="force_N")}, "missing column(s) force_N"),
    ({"one": lambda df: df[df.trial == 0]}, "1 trial(s)"),
    ({"late": lambda df: df.assign(release_time_s=5.0)}, "no release"),
    ({"back": _set("time_s", 5, 0.0)}, "not strictly increasing"),
    ({"nan": _set("force_N", 7, np.nan)}, "NaN"),
])
def test_bad_trials_one_line(tmp_path, change, words):
    with pytest.raises(InputError, match=re.escape(words)) as e:
        read_trials(_trials_csv(tmp_path, **change))
    assert "\n" not in str(e.value)


def test_bad_trials_cli_exit_2(tmp_path):
    r = _cli(str(_trials_csv(tmp_path, nan=_set("force_N", 7, np.nan))), "--out", str(tmp_path / "o"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "NaN" in lines[0], r.stderr
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def hidden_cases():
    """Two hidden muscles (seeds 101, 102), the thesis protocol at 100 Hz, 1 um and 1 % noise, 1 kHz
    off the solver's grid; each identified from the prior (one start: the pytest budget)."""
    def case(seed):
        rng = np.random.default_rng(seed)
        muscle = hidden_muscle(rng)
        trials = thesis_trials(muscle, rng)
        plain = [Trial(t.name, t.frequency_hz, t.load_N, t.release_time_s, t.time_s.copy(), t.length_mm.copy(),
                       t.force_N.copy()) for t in trials]
        return muscle, trials, identify(plain, starts=1, seed=seed)

    with ThreadPoolExecutor(max_workers=2) as pool:  # the kernel releases the GIL: a core each
        return list(pool.map(case, (101, 102)))


def test_hidden_fv_within_2_percent_and_covered(hidden_cases):
    errors, sigmas = [], []
    for muscle, _, res in hidden_cases:
        truth = np.array(muscle.ratios)
        thesis = np.array(THESIS_RELATIONS.fv[100][1])  # fv(0) = 1 at 100 Hz
        moved = np.abs(truth - thesis) >= 0.05 * np.where(thesis == 0, 1.0, thesis) - 1e-12
        assert np.all(moved[np.array(muscle.nodes) != 0])  # the hidden fv is >= 5 % off the table
        ok = res.identified & (res.nodes != 0)
        assert ok.sum() >= 1  # the thesis protocol pins at least fv(5.5 cm/s)
        errors += list(res.ratios[ok] - truth[ok])
        sigmas += list(res.ratio_sd[ok])
        assert res.fits, res.warning()
        assert not np.any(res.identified & (np.abs(res.nodes) >= 22))
    errors, sigmas = np.array(errors), np.array(sigmas)
    assert np.sqrt(np.mean(errors ** 2)) <= 0.02  # of fv(0)
    assert np.all(np.abs(errors) <= 3 * sigmas)  # 3-sigma here; 95 % over 20 seeds: the benchmark


def test_hidden_parameters_covered(hidden_cases):
    for muscle, _, res in hidden_cases:
        for name, truth in muscle.parameters.items():
            est, sd, _ = res.parameters[name]
            assert abs(est - truth) <= 4 * sd, (name, est, truth, sd)
        est, sd, _ = res.parameters["force_scale"]
        assert abs(est - muscle.fv0) <= 4 * sd  # the thesis's fv(0) at 100 Hz is 1


def test_outputs_and_cli(hidden_cases, tmp_path):
    muscle, trials, res = hidden_cases[0]
    paths = write_outputs(res, tmp_path / "o")
    fv = pd.read_csv(tmp_path / "o" / "fv.csv")
    assert list(fv.columns) == ["velocity_cm_s", "fv_ratio", "ci_low", "ci_high", "identified"]
    assert np.allclose(fv.ci_high - fv.fv_ratio, Z95 * res.ratio_sd)
    par = pd.read_csv(tmp_path / "o" / "parameters.csv")
    assert list(par.columns) == ["name", "estimate", "ci_low", "ci_high", "nominal"]
    assert {"force_scale", "se_stiffness", "load_mass"} <= set(par.name)
    assert (tmp_path / "o" / "fit.png").stat().st_size > 10_000 and len(paths) == 5
    # the file route gives the same trials to the estimator (a CSV round trip, no fit here)
    from musclepipe.studies.identify.trials import from_frame
    back = from_frame(to_frame(trials))
    assert [t.load_N for t in back] == [t.load_N for t in trials]
    assert np.array_equal(back[3].force_N, trials[3].force_N)


def test_structure_mismatch_warns():
    """Data from a muscle whose velocity filter is 300 taps, fitted with the thesis's 500: the
    residual-to-noise ratio says the model does not fit."""
    rng = np.random.default_rng(7)
    muscle = hidden_muscle(rng, filter_taps=300)
    res = identify(thesis_trials(muscle, rng), starts=1)
    assert not res.fits and res.warning().startswith("warning: the model does not fit")
