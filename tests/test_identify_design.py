"""The quick-release protocol designed by the identify fit's Fisher information
(`musclepipe identify-design`, musclepipe/studies/identify/{design,search,protocol}.py), its
config, and the designed protocol checked on a hidden muscle it was not designed for.  The
20-seed check is `python benchmarks/identify_coverage.py --protocol designed` (docs/identify.md)."""

import itertools
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import cli_in_process

from musclepipe.errors import InputError
from musclepipe.studies.identify.design import information, nominal_muscle
from musclepipe.studies.identify.forward import Forward
from musclepipe.studies.identify.prior import default_prior
from musclepipe.studies.identify.protocol import Protocol, TrialDesign, from_config, thesis_protocol, to_config
from musclepipe.studies.identify.search import Budget, candidates, score, select
from musclepipe.studies.identify.synthetic import isometric_force, protocol_frames
from musclepipe.studies.identify.trials import measured

ROOT = Path(__file__).parents[1]
CLI = [sys.executable, "-m", "musclepipe.cli.main"]
SMALL = Protocol("small", (TrialDesign(0.5, 0.05, 0.2), TrialDesign(1.75, 0.05, 0.1), TrialDesign(-0.25, 0.0575, 0.06)),
                 1.0)


def test_per_trial_information_adds_up_to_the_joint_fit():
    """The design sums one Fisher matrix per trial, computed one clamp setting per batch; the fit
    takes all trials at once.  Here the joint whitened Jacobian of one Forward over all trials
    (one batch), independently assembled, against the sum."""
    m = nominal_muscle()
    noise = (1e-3, 0.08)
    info = information(SMALL, m, noise=noise)
    trials = [measured(fr, f"t{j}", None, 1000.0) for j, fr in enumerate(protocol_frames(m, SMALL, refine=1))]
    fw = Forward(trials, default_prior(), noise)
    x = np.concatenate([np.array(m.ratios)[fw.form.free], [1.0], np.ones(len(fw.free))])
    J = fw.jacobian(x, fw.evaluate(x))
    joint = J.T @ J
    summed = sum(info.matrices)
    assert np.allclose(summed, joint, rtol=1e-6, atol=1e-6 * np.abs(joint).max())
    # and the per-trial pieces differ (the sum is not one trial's matrix three times)
    assert not np.allclose(info.matrices[0], info.matrices[1], rtol=0.1)


def test_explored_range_stops_at_each_trial_record():
    """A trial recorded 0.03 s after the release, simulated in a batch to the other's 0.2 s,
    explores the filtered velocities up to its own last sample only (read here from its own
    frame, and from the same trial recorded 0.06 s: it goes on lengthening faster)."""
    m = nominal_muscle()
    p = Protocol("two", (TrialDesign(2.0, 0.05, 0.03), TrialDesign(0.5, 0.05, 0.2)), 1.0)
    cols = ("total_length_mm", "se_force_N", "ce_velocity_filtered_cm_s")
    frames = protocol_frames(m, p, refine=1, columns=cols)
    info = information(p, m, noise=(1e-3, 0.08))
    vf = frames[0]["ce_velocity_filtered_cm_s"].to_numpy()
    t = frames[0]["time_s"].to_numpy()
    assert t[-1] == pytest.approx(1.03)
    assert info.vf_ranges[0][0] == pytest.approx(vf.min(), abs=0.05)
    longer = protocol_frames(m, Protocol("x", (TrialDesign(2.0, 0.05, 0.06),), 1.0), refine=1,
                             columns=cols)[0]["ce_velocity_filtered_cm_s"].min()
    assert longer < info.vf_ranges[0][0] - 0.3  # -13.0 against -12.4


def test_config_round_trip(tmp_path):
    """to_config writes a sweep config that `musclepipe sweep` validates, from_config reads back
    the same trials (fractions, clamps, record lengths, release time)."""
    m = nominal_muscle()
    p = Protocol("rt", SMALL.trials, 0.755)
    fiso = {ce: isometric_force(m, ce, p.release_s) for ce in p.holds}
    text = to_config(p, fiso, "a header\nover two lines")
    path = tmp_path / "p.toml"
    path.write_text(text)
    back = from_config(path, lambda ce, r: isometric_force(m, ce, r))
    assert back.release_s == 0.755 and len(back.trials) == 3
    got = sorted((t.ce_initial_m, t.post_s, round(t.load_fraction, 6)) for t in back.trials)
    assert got == sorted((t.ce_initial_m, t.post_s, t.load_fraction) for t in p.trials)


def test_selection_matches_brute_force():
    """Greedy selection plus exchange against every multiset of 3 of a 10-candidate pool."""
    m = nominal_muscle()
    b = Budget(clamps_mm=(50.0, 57.5), load_fractions=(-0.5, 0.0, 0.5, 1.5, 2.0), release_times=(1.0,), phases=(0.0,),
               trials=3, muscles=1)
    pool = candidates([m], {0.05: 0.83, 0.0575: 0.92}, 1.0, b)
    infos = [information(pool, m)]
    sel, best = select(infos, b)
    brute = min(score(infos[0].widths(c), b) for c in itertools.combinations_with_replacement(range(len(pool.trials)), 3))
    assert best == pytest.approx(brute, abs=1e-9)
    assert best < score(infos[0].widths([0, 1, 2]), b)  # not just any three


def test_designed_config_beats_the_thesis_protocol():
    """configs/identify-protocol.toml (as identify-design wrote it), at the nominal muscle: every
    node from -22 to +22 cm/s explored with a 95 % half-width <= 0.03 fv(0); the thesis protocol
    pins 5.5 cm/s only."""
    m = nominal_muscle()
    p = from_config(ROOT / "configs" / "identify-protocol.toml", lambda ce, r: isometric_force(m, ce, r))
    w = information(p, m).widths(range(len(p.trials)))
    t = information(thesis_protocol(), m).widths(range(7))
    band = (np.abs(w.nodes) <= 22) & (w.nodes != 0)
    assert np.all(w.explored[band]) and np.all(w.half_width[band] <= 0.03), (w.vf_range, w.half_width)
    ok_thesis = t.explored & (t.half_width <= 0.03) & (t.nodes != 0)
    assert list(t.nodes[ok_thesis]) == [5.5]


@pytest.mark.parametrize("args, words", [
    (["--criterion", "median"], "criterion 'median'"),
    (["--target", "5,10"], "must span 0"),
    (["--clamps-mm", "70"], "20..60 mm"),
    (["--trials", "1"], "--trials 1"),
    (["--loads", "a,b"], "comma-separated numbers"),
    (["--frequency", "50"], "no thesis fv table"),
])
def test_cli_bad_input_one_line(tmp_path, args, words):
    from typer.testing import CliRunner

    from musclepipe.cli.main import app

    r = CliRunner().invoke(app, ["identify-design", "--out", str(tmp_path / "o"), *args])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], r.stderr
    assert not (tmp_path / "o").exists()


def test_cli_small_search_writes_everything(tmp_path):
    """A small search through the CLI: every file, the config readable back, and the report's
    section built from the files (none where the study did not run)."""
    from musclepipe.analysis.identify_design_section import identify_design_study

    assert identify_design_study(tmp_path) is None
    r = cli_in_process("identify-design", "--out", str(tmp_path / "identify-design"), "--clamps-mm", "50,57.5", "--loads",
                       "-0.5,0,1.75", "--release-times", "1.0", "--phases", "0", "--muscles", "1", "--trials", "3",
                       "--config-out", str(tmp_path / "p.toml"))
    assert r.returncode == 0, r.stderr
    o = tmp_path / "identify-design"
    w = pd.read_csv(o / "widths.csv")
    assert list(w.columns) == ["velocity_cm_s", "target", "thesis_half_width", "thesis_explored",
                               "designed_half_width", "designed_explored"]
    assert list(w.velocity_cm_s[w.target]) == [-22, -11, -5.5, 5.5, 11, 16.5, 22]
    assert (o / "design.png").stat().st_size > 10_000
    assert (o / "protocol.toml").read_text() == (tmp_path / "p.toml").read_text()
    m = nominal_muscle()
    p = from_config(o / "protocol.toml", lambda ce, r: isometric_force(m, ce, r))
    assert len(p.trials) == 3 and p.release_s == 1.0
    assert "criterion_designed" in (o / "summary.txt").read_text()
    section = identify_design_study(tmp_path)
    assert section.figures[0][0] == o / "design.png"
    rows = [line for line in section.markdown.splitlines() if line.startswith("| ") and "node" not in line]
    assert len(rows) == len(w)  # one row per node
    assert "are 5.5 cm/s with the thesis protocol" in section.markdown  # thesis protocol: 5.5 only


def test_budget_checks():
    with pytest.raises(InputError, match="CE bounds"):
        Budget(ce_bounds=(0.5, 1.4)).check()
    with pytest.raises(InputError, match="release times"):
        Budget(release_times=(0.1,)).check()


def test_force_noise_on_a_hold_that_has_not_settled():
    """The late hold of a long clamp still creeps at the release (CE initial 57.5 mm: 11.05 ->
    15.21 N over the last 0.4 s before 0.75 s) and its ripple grows with it.  Made here from formulas,
    not the simulator: an exponential approach, a 100 Hz sawtooth-like ripple scaled by the level,
    white noise of 0.07 N.  The estimate must be the noise, not the drift (a linear trend with
    fixed harmonics reads ~3 x on the simulated designed protocol)."""
    from musclepipe.studies.identify.noise import force_noise
    from musclepipe.studies.identify.trials import Trial

    rng = np.random.default_rng(3)
    trials = []
    for j in range(4):
        t = 3.5e-4 + np.arange(0, 0.85, 1e-3)
        level = 15.8 - 6.0 * np.exp(-t / 0.3)
        phase = (t * 100.0) % 1.0
        ripple = 0.012 * level * (np.exp(-phase / 0.3) - 0.3)
        f = level + ripple + rng.normal(0, 0.07, t.size)
        trials.append(Trial(f"t{j}", 100, 1.0, 0.75, t, np.full(t.size, 50.0), f))
    assert force_noise(trials) == pytest.approx(0.07, rel=0.05)


def hill_ratios(v, vmax, k, fecc, ve):
    """Hill (1938) in his own form, (f + a)(v + b) = (1 + a) b with a = k, b = k vmax (f = F/F0),
    for shortening; for lengthening f = 1 + (fecc - 1) (-v) / (ve - v), rising from 1 to fecc."""
    v = np.asarray(v, float)
    a, b = k, k * vmax
    short = (1 + a) * b / (v + b) - a
    length = 1 + (fecc - 1) * (-v) / (ve - v)
    return np.where(v >= 0, short, length)


HILL_TRUTH = np.array([38.0, 0.32, 1.45, 4.5])  # vmax cm/s, k, eccentric plateau, its velocity cm/s


@pytest.fixture(scope="module")
def designed_fits():
    """Two hidden muscles recorded with configs/identify-protocol.toml (1 um, 1 % noise, 1 kHz off
    the solver's grid), each identified from the arrays alone, one start: seed 103 with the
    default fv nodes, seed 7 with a Hill-shaped hidden fv and the prior's Hill form."""
    from concurrent.futures import ThreadPoolExecutor
    from dataclasses import replace

    from musclepipe.studies.identify import identify
    from musclepipe.studies.identify.synthetic import DENSE_CM_S, hidden_muscle, protocol_trials

    m = nominal_muscle()
    p = from_config(ROOT / "configs" / "identify-protocol.toml", lambda ce, r: isometric_force(m, ce, r))

    def nodes_case():
        rng = np.random.default_rng(103)
        muscle = hidden_muscle(rng)
        return muscle, identify(protocol_trials(muscle, p, rng), starts=1, seed=103)

    def hill_case():
        rng = np.random.default_rng(7)
        base = hidden_muscle(rng)
        # the curve itself, as a dense table (the simulator's linear interpolation between the
        # thesis's nodes would be another fv, which the hill form cannot take)
        muscle = replace(base, nodes=DENSE_CM_S, ratios=tuple(float(r) for r in hill_ratios(DENSE_CM_S, *HILL_TRUTH)))
        return muscle, identify(protocol_trials(muscle, p, rng), replace(default_prior(), form="hill"), starts=1, seed=7)

    with ThreadPoolExecutor(max_workers=2) as pool:
        a, b = pool.submit(nodes_case), pool.submit(hill_case)
        return a.result(), b.result()


def test_designed_protocol_on_a_hidden_muscle(designed_fits):
    """What the 20-seed check (benchmarks/identify_coverage.py --protocol designed) found on every
    seed: fv identified from -11 to +16.5 cm/s at least (the thesis protocol: 5.5 only), within
    3 sd and 2 % fv(0) of the truth, no node outside the explored velocities claimed."""
    muscle, res = designed_fits[0]
    assert res.fits, res.warning()
    truth = np.array(muscle.ratios)
    ok = res.fv.identified & (res.fv.nodes != 0)
    assert set(res.fv.nodes[ok]) >= {-11.0, -5.5, 5.5, 11.0, 16.5}
    assert not np.any(ok & ((res.fv.nodes < res.fv.explored[0]) | (res.fv.nodes > res.fv.explored[1])))
    err = res.fv.ratios[ok] - truth[ok]
    assert np.sqrt(np.mean(err ** 2)) <= 0.02
    assert np.all(np.abs(err) <= 3 * res.fv.sd[ok]), (res.fv.nodes[ok], err / res.fv.sd[ok])
    for name, value in muscle.parameters.items():
        est, sd, _ = res.outcome.parameters[name]
        assert abs(est - value) <= 4 * sd, (name, est, value, sd)


def test_hill_form_recovers_a_hidden_hill_curve(designed_fits):
    """fv of the hidden muscle is a Hill hyperbola and a saturating eccentric branch (written here
    in Hill's own form), fitted with `[fv] form = "hill"`: its four parameters within 3 sd, each
    pinned to 1 % (95 %), the fit check passing."""
    _, res = designed_fits[1]
    assert res.fits, res.warning()
    assert res.fitted.names[:4] == ("vmax_cm_s", "hill_k", "ecc_plateau", "ecc_velocity_cm_s")
    sd = np.sqrt(np.diag(res.uncertainty.cov))[:4]
    assert np.all(np.abs(res.fitted.x[:4] - HILL_TRUTH) <= 3 * sd), (res.fitted.x[:4], sd)
    assert np.all(1.96 * sd <= 0.01 * HILL_TRUTH), sd
    assert np.all(res.fv.identified[np.abs(res.fv.nodes) <= 16.5])


@pytest.mark.parametrize("text, words", [
    ('[fv]\nform = "hyperbola"\n', "fv form 'hyperbola' is not one of nodes, table, hill, spline"),
    ('[fv]\nform = "hill"\nshape = 2\n', "[fv] takes form, velocity_cm_s and knots_cm_s"),
    ('[fv]\nform = "spline"\nknots_cm_s = [0, 2, 4]\n', "knots_cm_s must increase strictly, include 0 and a knot on each"),
    ('[fv]\nform = "hill"\nvelocity_cm_s = [-5, 5, 10]\n', "must increase strictly and include 0"),
])
def test_hill_prior_errors_one_line(tmp_path, text, words):
    from musclepipe.studies.identify.prior import load_prior

    p = tmp_path / "prior.toml"
    p.write_text(text)
    with pytest.raises(InputError, match=re.escape(words)):
        load_prior(p)
    if "hyperbola" not in text:  # the CLI's one line and exit 2 (a real process), once
        return
    csv = tmp_path / "t.csv"
    t = np.arange(0, 1.2, 1e-3)
    pd.concat([pd.DataFrame({"trial": j, "frequency_hz": 100, "load_N": 1.0 + j, "release_time_s": 1.0, "time_s": t,
                             "total_length_mm": 50.0, "force_N": np.sin(t)}) for j in range(2)]).to_csv(csv, index=False)
    r = subprocess.run([*CLI, "identify", str(csv), "--out", str(tmp_path / "o"), "--prior", str(p)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [r.stderr.strip()], r.stderr
    assert r.stderr.startswith("error: ") and words in r.stderr


def test_sweep_the_designed_config_and_identify_it(tmp_path):
    """The experimenter's route: `musclepipe sweep configs/identify-protocol.toml`, then `identify
    --data D --config` the same file (the thesis muscle, so the truth is the thesis table and
    values; 1 um, 1 % noise, 1 kHz).  The sweep integrates at the simulator's own step count (1
    a sample), the fit at 2: 3 sd at the nodes, 4 sd for the parameters, as for the thesis
    protocol's --data test."""
    import musclepipe as mp
    from musclepipe.model.relations import THESIS_RELATIONS
    from musclepipe.studies.identify.fit import Z95

    cfg = ROOT / "configs" / "identify-protocol.toml"
    mp.sweep(cfg, tmp_path / "data", jobs=1)
    out = tmp_path / "o"
    r = cli_in_process("identify", "--data", str(tmp_path / "data"), "--config", str(cfg), "--out", str(out),
                       "--starts", "1")
    assert r.returncode == 0, r.stderr
    assert "trials = 7" in (out / "summary.txt").read_text()
    fv = pd.read_csv(out / "fv.csv")
    truth = np.array(THESIS_RELATIONS.fv[100][1])  # fv(0) = 1 at 100 Hz
    ok = fv.identified.to_numpy() & (fv.velocity_cm_s.to_numpy() != 0)
    assert set(fv.velocity_cm_s[ok]) >= {-22.0, -11.0, -5.5, 5.5, 11.0, 16.5, 22.0}
    sd = (fv.ci_high - fv.fv_ratio).to_numpy() / Z95
    assert np.all(np.abs(fv.fv_ratio.to_numpy()[ok] - truth[ok]) <= 3 * sd[ok])
    par = pd.read_csv(out / "parameters.csv").set_index("name")
    half = (par.ci_high - par.estimate) / Z95
    assert np.all(np.abs(par.estimate - par.nominal) <= 4 * half), par
    r = cli_in_process("identify", "--config", str(cfg), "--out", str(out))
    assert r.returncode == 2 and r.stderr.startswith("error: ") and len(r.stderr.strip().splitlines()) == 1
