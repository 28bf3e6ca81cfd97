"""`musclepipe identify`: fv and the muscle's parameters from noisy quick-release trials,
tested on hidden muscles the estimator is not given (it gets plain arrays: time, length, force
and each trial's protocol).  The 20-seed coverage study is `python benchmarks/identify_coverage.py`
(docs/identify.md); here two seeds with 3-sigma intervals, and a structure mismatch."""

import re
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pandas as pd
import pytest
from conftest import cli_in_process

import musclepipe as mp
from musclepipe.model.relations import THESIS_RELATIONS, Relations
from musclepipe.numerics.solve import RunSpec, simulate_batch
from musclepipe.errors import InputError
from musclepipe.studies.identify import identify, read_trials
from musclepipe.studies.identify.fit import Z95
from musclepipe.studies.identify.outputs import write_outputs
from musclepipe.studies.identify.synthetic import hidden_muscle, thesis_trials
from musclepipe.studies.identify.trials import Trial, to_frame

def _cli(*args):
    """`musclepipe identify ARGS` in this process, as the console script runs it."""
    return cli_in_process("identify", *args)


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
        ok = res.fv.identified & (res.fv.nodes != 0)
        assert ok.sum() >= 1  # the thesis protocol pins at least fv(5.5 cm/s)
        errors += list(res.fv.ratios[ok] - truth[ok])
        sigmas += list(res.fv.sd[ok])
        assert res.fits, res.warning()
        assert not np.any(res.fv.identified & (np.abs(res.fv.nodes) >= 22))
    errors, sigmas = np.array(errors), np.array(sigmas)
    assert np.sqrt(np.mean(errors ** 2)) <= 0.02  # of fv(0)
    assert np.all(np.abs(errors) <= 3 * sigmas)  # 3-sigma here; 95 % over 20 seeds: the benchmark


def test_hidden_parameters_covered(hidden_cases):
    for muscle, _, res in hidden_cases:
        for name, truth in muscle.parameters.items():
            est, sd, _ = res.outcome.parameters[name]
            assert abs(est - truth) <= 4 * sd, (name, est, truth, sd)
        est, sd, _ = res.outcome.parameters["force_scale"]
        assert abs(est - muscle.fv0) <= 4 * sd  # the thesis's fv(0) at 100 Hz is 1


def test_outputs_and_cli(hidden_cases, tmp_path):
    muscle, trials, res = hidden_cases[0]
    paths = write_outputs(res, tmp_path / "o")
    fv = pd.read_csv(tmp_path / "o" / "fv.csv")
    assert list(fv.columns) == ["velocity_cm_s", "fv_ratio", "ci_low", "ci_high", "identified"]
    assert np.allclose(fv.ci_high - fv.fv_ratio, Z95 * res.fv.sd)
    par = pd.read_csv(tmp_path / "o" / "parameters.csv")
    assert list(par.columns) == ["name", "estimate", "ci_low", "ci_high", "nominal", "on_bound"]
    assert {"force_scale", "se_stiffness", "load_mass"} <= set(par.name)
    assert (tmp_path / "o" / "fit.png").stat().st_size > 10_000 and len(paths) == 8
    # the file route gives the same trials to the estimator (a CSV round trip, no fit here)
    from musclepipe.studies.identify.trials import from_frame
    back = from_frame(to_frame(trials))
    assert [t.load_N for t in back] == [t.load_N for t in trials]
    assert np.array_equal(back[3].force_N, trials[3].force_N)


def test_structure_mismatch_warns():
    """Data from a muscle whose velocity filter is 300 taps, fitted with the thesis's 500: the
    residual-to-noise ratio says the model does not fit.  Two of the thesis's seven loads show it
    as plainly as all seven (seed 7: residuals ~50 x the noise with either, the length channel's z
    4e5 or 9e5 against the check's threshold of 3.5), at a fraction of the fit's cost."""
    rng = np.random.default_rng(7)
    muscle = hidden_muscle(rng, filter_taps=300)
    res = identify(thesis_trials(muscle, rng, fractions=(0.2, 0.65)), starts=1)
    assert not res.fits and res.warning().startswith("warning: the model does not fit")


def test_data_path_thesis_runs_cli(tmp_path):
    """``identify --data D``: a sweep of only the 100 Hz thesis-protocol runs of
    configs/quick-release.toml (the thesis muscle, so the truth is the thesis table and values),
    resampled to 1 kHz with 1 um and 1 % Fmax noise, identified through the CLI."""
    import tomllib

    from pathlib import Path

    cfg = tomllib.loads((Path(__file__).parents[1] / "configs" / "quick-release.toml").read_text())["sweep"]
    cfg["grid"] = [g for g in cfg["grid"] if g["frequencies"] == 100 and "set" not in g]
    assert len(cfg["grid"]) == 1 and len(cfg["grid"][0]["loads"]) == 8  # ef = 0 and the seven loads
    mp.sweep(cfg, tmp_path / "data", jobs=1)
    out = tmp_path / "o"
    r = _cli("--data", str(tmp_path / "data"), "--frequency", "100", "--out", str(out), "--starts", "1")
    assert r.returncode == 0, r.stderr
    summary = (out / "summary.txt").read_text()
    assert "trials = 7" in summary
    sig_l = float(re.search(r"noise_length_mm = (\S+)", summary).group(1))
    sig_f = float(re.search(r"noise_force_N = (\S+)", summary).group(1))
    assert abs(sig_l / 1e-3 - 1) < 0.05  # the 1 um added, estimated from ~1000 hold samples a trial
    assert abs(sig_f / (0.01 * 7.77) - 1) < 0.05  # 1 % of Table 5.5's Fmax at 100 Hz
    fv = pd.read_csv(out / "fv.csv")
    x, y = THESIS_RELATIONS.fv[100]
    truth = np.array(y) / THESIS_RELATIONS.fv_factor(100, 0.0)
    ok = fv.identified.to_numpy() & (fv.velocity_cm_s.to_numpy() != 0)
    assert list(fv.velocity_cm_s[ok]) == [5.5]
    # the sweep's runs are integrated at the simulator's own RK4 step count (1 a sample), the fit
    # at 2: a bias of a fraction of an sd (benchmarks/identify_mismatch.py), hence 3 sd, not 95 %
    sd = (fv.ci_high - fv.fv_ratio).to_numpy() / Z95
    assert np.all(np.abs(fv.fv_ratio.to_numpy()[ok] - truth[ok]) <= 3 * sd[ok])
    par = pd.read_csv(out / "parameters.csv").set_index("name")
    half = (par.ci_high - par.estimate) / Z95
    assert np.all(np.abs(par.estimate - par.nominal) <= 4 * half), par  # the thesis's values are the truth


def test_jacobian_matches_central_differences():
    """The batched Jacobian (one simulate_batch call, a run per perturbed unknown and trial, each
    with its own fv table) against central differences of single evaluations, column by column."""
    from musclepipe.studies.identify.forward import Forward
    from musclepipe.studies.identify.prior import default_prior

    rng = np.random.default_rng(5)
    muscle = hidden_muscle(rng)
    trials = thesis_trials(muscle, rng, fractions=(0.2, 0.65))
    fw = Forward(trials, default_prior(), (1e-3, 0.08))
    fw.set_window(0.03)  # the hold and 30 ms of the release: cheap, and every kind of column
    x = fw.x0 * np.concatenate([np.full(fw.n_fv, 0.97), [1.02], np.linspace(0.9, 1.1, len(fw.free))])
    base = fw.evaluate(x)
    J = fw.jacobian(x, base)
    cols = np.flatnonzero(np.linalg.norm(J, axis=0) > 0)
    assert {fw.n_fv, *range(fw.n_fv + 1, x.size)} <= set(cols)  # force scale and parameters reached
    assert any(fw.names[j] == "fv@5.5" for j in cols)
    for j in cols:
        h = 1e-4 * abs(x[j])
        up, down = x.copy(), x.copy()
        up[j] += h
        down[j] -= h
        central = (fw.evaluate(up).residuals - fw.evaluate(down).residuals) / (2 * h)
        assert np.linalg.norm(J[:, j] - central) <= 1e-3 * np.linalg.norm(central), fw.names[j]


def test_synthetic_data_match_the_fit_model_at_the_truth():
    """Noise-free data of a hidden muscle that needs 1 RK4 step a sample, the fit's forward model
    (2 steps) at the true unknowns: the residual is the model error the intervals ignore.  Data at
    the simulator's own step count leave 0.0048 noise units rms (a -0.38 sd bias at fv(5.5), seed
    1001, benchmarks/identify_mismatch.py); the 4 x finer data 0.0002."""
    from musclepipe.model.parameters import resolve
    from musclepipe.numerics.solve import auto_substeps
    from musclepipe.studies.identify.forward import Forward
    from musclepipe.studies.identify.prior import default_prior

    muscle = hidden_muscle(np.random.default_rng(1001))
    assert auto_substeps(resolve(muscle.overrides())) == 1
    trials = thesis_trials(muscle, np.random.default_rng(1001), fractions=(0.2, 0.65), length_noise_mm=0.0,
                           force_noise_frac=0.0)
    prior = default_prior()
    fw = Forward(trials, prior, (1e-3, 0.08))
    assert fw.substeps == 2
    x = np.concatenate([np.asarray(muscle.ratios)[fw.form.free], [muscle.fv0 / fw.fv0],
                        [muscle.parameters[p.name] / p.nominal for p in prior.free]])
    r = fw.evaluate(x).residuals
    assert np.sqrt(np.mean(r ** 2)) <= 1e-3
