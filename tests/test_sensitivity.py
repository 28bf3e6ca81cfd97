"""Global sensitivity analysis (docs/sensitivity.md): known indices, physics the simulator must obey,
intervals that shrink like 1/sqrt(N), divergent runs reported, bad input in one line."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from musclepipe.cli.main import app
from musclepipe.studies.sensitivity import StudyConfig, run_study, study_from_dict

# Ishigami & Homma (1990), a = 7, b = 0.1, X ~ U(-pi, pi)^3: the indices in closed form
# (Sobol' & Levitan 1999; SALib's documentation lists the same numbers)
A, B = 7.0, 0.1
V = A**2 / 8 + B * math.pi**4 / 5 + B**2 * math.pi**8 / 18 + 0.5
V1 = 0.5 * (1 + B * math.pi**4 / 5) ** 2
V2 = A**2 / 8
V13 = B**2 * math.pi**8 * (1 / 18 - 1 / 50)
S1_TRUE = np.array([V1 / V, V2 / V, 0.0])
ST_TRUE = np.array([(V1 + V13) / V, V2 / V, V13 / V])


def ishigami(x):
    return {"y": np.sin(x[:, 0]) + A * np.sin(x[:, 1]) ** 2 + B * x[:, 2] ** 4 * np.sin(x[:, 0])}


def _ishigami_cfg(n, **kw):
    return StudyConfig(name="ishigami", parameters=tuple((f"x{i}", -math.pi, math.pi) for i in (1, 2, 3)),
                       outputs=("y",), samples=n, seed=1, **kw)


def test_ishigami_indices_within_their_intervals(tmp_path):
    r = run_study(_ishigami_cfg(1024), tmp_path, function=ishigami)
    t = pd.read_csv(tmp_path / "indices.csv")  # the file the report reads, not the frame in memory
    assert list(t.columns[:6]) == ["output", "parameter", "S1", "S1_conf", "ST", "ST_conf"]
    assert list(t["parameter"]) == ["x1", "x2", "x3"]
    assert np.all(np.abs(t["S1"] - S1_TRUE) <= t["S1_conf"]), t
    assert np.all(np.abs(t["ST"] - ST_TRUE) <= t["ST_conf"]), t
    s2 = pd.read_csv(tmp_path / "s2.csv").set_index(["parameter_1", "parameter_2"])
    s13 = s2.loc[("x1", "x3")]
    assert abs(s13["S2"] - V13 / V) <= s13["S2_conf"], s2
    assert abs(s2.loc[("x1", "x2"), "S2"]) <= s2.loc[("x1", "x2"), "S2_conf"]
    assert (tmp_path / "indices.png").stat().st_size > 10_000
    assert r.excluded.empty and (t["blocks_dropped"] == 0).all() and (t["blocks_used"] == 1024).all()


def test_intervals_shrink_like_one_over_sqrt_n(tmp_path):
    conf = {}
    for n in (256, 4096):
        t = run_study(_ishigami_cfg(n), tmp_path / str(n), function=ishigami, plot=False).indices
        conf[n] = np.r_[t["S1_conf"], t["ST_conf"]].mean()
    ratio = conf[256] / conf[4096]
    assert 3.0 < ratio < 5.3, (conf, ratio)  # sqrt(4096 / 256) = 4


def test_points_with_no_value_are_left_out_by_block_and_listed(tmp_path):
    def holes(x):
        y = ishigami(x)["y"].copy()
        y[x[:, 0] > 2.9] = np.nan  # a "diverged" region
        return {"y": y}

    cfg = _ishigami_cfg(256)
    r = run_study(cfg, tmp_path, function=holes, plot=False)
    ex = pd.read_csv(tmp_path / "excluded.csv")
    assert len(ex) > 0 and (ex["x1"] > 2.9).all()
    blocks = ex["block"].nunique()
    assert (r.indices["blocks_dropped"] == blocks).all() and (r.indices["blocks_used"] == 256 - blocks).all()
    assert r.indices[["S1", "ST"]].notna().all().all()


# ----------------------------------------------------------------------------- the simulator

M1 = {"sensitivity": {
    "name": "m1-physics", "model": 1, "frequency": 100, "method": "sobol", "samples": 32, "seed": 3,
    "outputs": ["saturation_point_N", "ending_point_mm"],
    "parameters": {"newtons_per_gram": {"relative": 0.2}, "se_stiffness": {"relative": 0.2},
                   "pe_damping": {"relative": 0.2}, "load_mass": {"relative": 0.2}}}}


@pytest.fixture(scope="module")
def m1_study(tmp_path_factory):
    d = tmp_path_factory.mktemp("sens")
    cfg = study_from_dict(M1)
    r = CliRunner().invoke(app, ["sensitivity", str(_toml(d / "m1.toml", M1)), "--data", str(d / "data"),
                                 "--out", str(d / "out"), "--jobs", "2"])
    assert r.exit_code == 0, r.output
    return cfg, d


def _toml(path, raw):
    lines = ["[sensitivity]"]
    for k, v in raw["sensitivity"].items():
        if k != "parameters":
            lines.append(f"{k} = {v!r}".replace("'", '"'))
    lines.append("[sensitivity.parameters]")
    for k, v in raw["sensitivity"]["parameters"].items():
        lines.append(f"{k} = " + (f"{{relative = {v['relative']}}}" if isinstance(v, dict) else str(list(v))))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_model1_saturation_point_scales_exactly_with_the_gain(m1_study):
    """Model 1 is linear in the CE force from a state at rest (docs/spec.md §2, §5.1), so the saturation
    point is newtons_per_gram times a function of the rest.  Saltelli's design pairs each base
    point A_j with AB_j, which differs from it in one parameter only: along the gain's pairs the
    saturation point must scale as the gain does."""
    cfg, d = m1_study
    pts = pd.read_csv(d / "out" / "points.csv")
    block, i = 2 * 4 + 2, cfg.names.index("newtons_per_gram")
    a, ab = pts.iloc[0::block].reset_index(drop=True), pts.iloc[1 + i::block].reset_index(drop=True)
    others = [n for n in cfg.names if n != "newtons_per_gram"]
    assert np.array_equal(a[others].to_numpy(), ab[others].to_numpy())
    gain_ratio = ab["newtons_per_gram"] / a["newtons_per_gram"]
    assert np.abs(gain_ratio - 1).max() > 0.05  # the pairs do change the gain
    np.testing.assert_allclose(ab["saturation_point_N"] / a["saturation_point_N"], gain_ratio, rtol=1e-7)  # measured: 1.2e-8


def test_model1_ending_point_follows_from_the_saturation_point(m1_study):
    """Isometric geometry (docs/spec.md §9): end = 40 - 2 sat / k_SE mm (k_SE in N/mm).  So the indices
    of the ending point are those of 40 - 2 sat / k_SE, computed from the saturation points and
    the sampled tendon stiffness through the same analysis; and load_mass, which the fixed end of
    Model 1 never moves, has no effect on either."""
    cfg, d = m1_study
    pts = pd.read_csv(d / "out" / "points.csv")
    derived = 40 - 2 * pts["saturation_point_N"] / (pts["se_stiffness"] / 1000)
    # in the steady state both bodies are at rest between the ripples: the identity is exact
    # (measured: 5.2e-13 mm; the thesis's tables obey it to 0.1 mm)
    assert np.abs(derived - pts["ending_point_mm"]).max() < 1e-9
    fn_cfg = StudyConfig(name="derived", parameters=cfg.parameters, outputs=("ending_point_mm",), samples=cfg.samples,
                         seed=cfg.seed)
    from musclepipe.studies.sensitivity.design import sample
    from musclepipe.studies.sensitivity.study import design_of

    x = sample(design_of(cfg))
    assert np.array_equal(x, pts[cfg.names].to_numpy())  # the same design, row for row
    got = run_study(fn_cfg, d / "derived", function=lambda x: {"ending_point_mm": derived.to_numpy()},
                    plot=False).indices.set_index("parameter")
    sim = pd.read_csv(d / "out" / "indices.csv")
    sim_end = sim[sim["output"] == "ending_point_mm"].set_index("parameter")
    for col in ("S1", "S1_conf", "ST", "ST_conf"):
        np.testing.assert_allclose(sim_end[col], got[col], rtol=1e-9, atol=1e-12)
    for out in ("saturation_point_N", "ending_point_mm"):
        lm = sim[(sim["output"] == out) & (sim["parameter"] == "load_mass")].iloc[0]
        assert lm["ST"] == 0.0 and abs(lm["S1"]) <= lm["S1_conf"]
    gain = sim[(sim["output"] == "saturation_point_N") & (sim["parameter"] == "newtons_per_gram")].iloc[0]
    assert gain["S1"] > 0.5  # +-20 % on the gain moves sat +-20 %: the largest share


def test_divergent_runs_are_recorded_and_left_out(tmp_path):
    raw = {"sensitivity": {"name": "diverge", "model": 4, "frequency": 100, "duration": 0.2, "substeps": 1,
                           "samples": 8, "outputs": ["saturation_point_N"],
                           "parameters": {"pe_damping": [49, 600], "se_stiffness": {"relative": 0.2}}}}
    r = CliRunner().invoke(app, ["sensitivity", str(_toml(tmp_path / "d.toml", raw)), "--data", str(tmp_path / "data"),
                                 "--out", str(tmp_path / "out"), "--jobs", "1"])
    assert r.exit_code == 0, r.output
    ex = pd.read_csv(tmp_path / "out" / "excluded.csv")
    assert len(ex) > 0 and ex["reason"].str.contains("diverged").all(), ex
    assert set(ex["run_id"]) <= {p.stem for p in (tmp_path / "data" / "failed").glob("*.json")}
    assert "left out of the indices of saturation_point_N" in r.stderr
    t = pd.read_csv(tmp_path / "out" / "indices.csv")
    assert (t["blocks_dropped"] == ex["block"].nunique()).all() and (t["blocks_dropped"] > 0).all()


# ----------------------------------------------------------------------------- bad input

GOOD = {"name": "x", "model": 1, "frequency": 100, "samples": 8, "outputs": ["saturation_point_N"],
        "parameters": {"se_stiffness": [1200, 1800], "pe_damping": [39, 59]}}
BAD = [
    ({"parameters": {"se_stifness": [1200, 1800], "pe_damping": [39, 59]}}, "unknown parameter 'se_stifness'; did you mean se_stiffness"),
    ({"outputs": ["saturation_point"]}, "unknown output 'saturation_point'; did you mean saturation_point_N"),
    ({"parameters": {"se_stiffness": [1800, 1200], "pe_damping": [39, 59]}}, "low must be below high"),
    ({"parameters": {"muscle_mass": [0, 0.03], "pe_damping": [39, 59]}}, "leaves the parameter's domain"),
    ({"parameters": {"pe_damping": [39, 59]}}, "needs at least 2"),
    ({"samples": 1000}, "not a power of 2 (Sobol sampling needs one); the nearest is 1024"),
    ({"samples": 5}, "the nearest is 4"),
    ({"samples": 8.5}, "sensitivity.samples = 8.5 must be a whole number >= 2"),
    ({"outputs": ["release_velocity_cm_s"]}, "measured for model(s) 9 only"),
    ({"method": "sobel"}, "did you mean sobol"),
]


@pytest.mark.parametrize("change, needle", BAD, ids=[b[1][:30] for b in BAD])
def test_bad_input_one_line_exit_2(tmp_path, change, needle):
    raw = {"sensitivity": {**GOOD, **change}}
    r = CliRunner().invoke(app, ["sensitivity", str(_toml(tmp_path / "c.toml", raw)), "--data", str(tmp_path / "data"),
                                 "--out", str(tmp_path / "out")])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], r.stderr
    assert not (tmp_path / "data").exists() and not (tmp_path / "out").exists()


def test_report_section_reads_the_indices_file(tmp_path):
    from musclepipe.analysis.sensitivity_section import sensitivity_section

    assert "Not run" in sensitivity_section(tmp_path / "none").markdown
    cols = ["output", "parameter", "S1", "S1_conf", "ST", "ST_conf", "blocks_used", "blocks_dropped"]
    pd.DataFrame([["y", "a", 0.70, 0.05, 0.75, 0.04, 64, 0], ["y", "b", 0.20, 0.05, 0.24, 0.03, 64, 0],
                  ["y", "c", 0.00, 0.004, 0.001, 0.002, 64, 0]], columns=cols).to_csv(tmp_path / "indices.csv", index=False)
    md = sensitivity_section(tmp_path, tmp_path).markdown
    assert "`y` is driven most by `a` (ST 0.75 ± 0.04, S1 0.70 ± 0.05), then `b` (ST 0.24 ± 0.03, S1 0.20 ± 0.05)" in md
    assert "interactions carry 0.10 of the variance (1 − ΣS1; within ± 0.10" in md
    assert "ST below 0.02 (95 %) for `c`" in md


def test_report_sentences_count_the_points_left_out_and_flag_unreliable_indices(tmp_path):
    from musclepipe.analysis.sensitivity_section import sensitivity_section

    cols = ["frequency_hz", "output", "parameter", "S1", "S1_conf", "ST", "ST_conf", "blocks_used", "blocks_dropped",
            "converged", "consistent", "sum_S1", "sum_S1_conf"]
    pd.DataFrame([[20, "y", "a", 0.70, 0.05, 0.75, 0.04, 60, 4, False, True, 0.9, 0.07],
                  [20, "y", "b", 0.20, 0.05, 0.10, 0.03, 60, 4, True, False, 0.9, 0.07],
                  [100, "y", "a", 0.70, 0.05, 0.75, 0.04, 64, 0, True, True, 0.9, 0.06],
                  [100, "y", "b", 0.20, 0.05, 0.24, 0.03, 64, 0, True, True, 0.9, 0.06]],
                 columns=cols).to_csv(tmp_path / "indices.csv", index=False)
    reason = "saturation point <= 0 (no net pull): no build-up time or release quantities"
    pd.DataFrame({"frequency_hz": [20] * 5 + [100], "output": ["y"] * 6, "point": range(6), "block": [0, 0, 1, 2, 3, 0],
                  "reason": [reason] * 4 + ["diverged", "x"]})[:5].to_csv(tmp_path / "excluded.csv", index=False)
    (tmp_path / "study.json").write_text('{"points": 384, "excluded_points": 5, "config": {"samples": 64}}')
    md = sensitivity_section(tmp_path, tmp_path).markdown
    line20 = next(ln for ln in md.splitlines() if ln.startswith("- 20 Hz"))
    assert f"(5 of 384 points had no value (4 {reason}; 1 diverged), so 4 of 64 base samples left out" in line20
    assert "`a` (ST 0.75 ± 0.04, S1 0.70 ± 0.05; not converged" in line20
    assert "`b` (ST 0.10 ± 0.03, S1 0.20 ± 0.05; inconsistent" in line20
    line100 = next(ln for ln in md.splitlines() if ln.startswith("- 100 Hz"))
    assert "left out" not in line100 and "converged" not in line100
    assert "interactions carry 0.10 ± 0.07 of the variance (1 − ΣS1)" in line20
    assert "interactions carry 0.10 ± 0.06 of the variance (1 − ΣS1)" in line100
    assert "5 (point, output) pairs had no value" in md
    assert "Checks: 3 of 4 indices converged" in md and "1 with S1 above ST beyond both intervals" in md


def test_morris_on_a_linear_function_gives_its_slopes(tmp_path):
    """y = 3 x1 - 0.5 x2 + 0 x3 on [0, 1]^3: every elementary effect of x_i is its slope (x in
    units of the range), so mu* = |slope| and sigma = 0 exactly."""
    cfg = StudyConfig(name="lin", parameters=tuple((f"x{i}", 0.0, 1.0) for i in (1, 2, 3)), outputs=("y",),
                      method="morris", samples=20, seed=2)
    (tmp_path / "indices-model7.png").write_bytes(b"an earlier study's figure")
    run_study(cfg, tmp_path, function=lambda x: {"y": 3 * x[:, 0] - 0.5 * x[:, 1]})
    assert not (tmp_path / "indices-model7.png").exists()  # not of these indices: removed
    t = pd.read_csv(tmp_path / "indices.csv").set_index("parameter")
    assert {"mu_star", "mu_star_conf", "sigma"} <= set(t.columns)
    np.testing.assert_allclose(t["mu_star"], [3.0, 0.5, 0.0], atol=1e-9)
    np.testing.assert_allclose(t["sigma"], 0.0, atol=1e-9)
    assert (tmp_path / "indices.png").is_file() and not (tmp_path / "s2.csv").exists()


# ----------------------------------------------------------------------------- bounded work

BIG = [
    ({"samples": 2**30}, "--max-runs"),                                     # Sobol: 2^30 * 6 runs
    ({"method": "morris", "samples": 100_000_000}, "--max-runs"),           # Morris: 1e8 * 3 runs
    ({"method": "morris", "samples": 1e8}, "--max-runs"),                   # TOML's 1e8, a float
]


@pytest.mark.parametrize("change, needle", BIG, ids=["sobol-2^30", "morris-1e8", "morris-float-1e8"])
def test_a_study_over_the_run_cap_is_refused_before_any_work(tmp_path, change, needle):
    import time

    raw = {"sensitivity": {**GOOD, **change}}
    t0 = time.perf_counter()
    r = CliRunner().invoke(app, ["sensitivity", str(_toml(tmp_path / "c.toml", raw)), "--data", str(tmp_path / "data"),
                                 "--out", str(tmp_path / "out")])
    assert time.perf_counter() - t0 < 10  # refused from the arithmetic, not after sampling
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], r.stderr
    assert "raise it with --max-runs" in lines[0]
    assert not (tmp_path / "data").exists() and not (tmp_path / "out").exists()


def test_max_runs_and_memory_budget_are_options(tmp_path):
    """--max-runs lowers (or raises) the cap; --max-memory the memory budget; each refusal names
    its limit and how to raise it."""
    raw = {"sensitivity": {**GOOD, "samples": 64}}  # 64 * 6 = 384 runs
    cfg = str(_toml(tmp_path / "c.toml", raw))
    args = ["sensitivity", cfg, "--data", str(tmp_path / "data"), "--out", str(tmp_path / "out")]
    r = CliRunner().invoke(app, [*args, "--max-runs", "383"])
    assert r.exit_code == 2 and "384 runs" in r.stderr and "--max-runs 383" in r.stderr, r.output
    r = CliRunner().invoke(app, [*args, "--max-runs", "10000000000", "--max-memory", "0.0001"])
    assert r.exit_code == 2 and "--max-memory" in r.stderr and "memory budget" in r.stderr, r.output
    assert len(r.stderr.strip().splitlines()) == 1
    r = CliRunner().invoke(app, [*args, "--max-runs", "many"])
    assert r.exit_code == 2 and r.stderr.startswith("error: --max-runs"), r.output
    assert not (tmp_path / "data").exists() and not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- are the indices reliable?

def test_half_design_estimates_are_the_study_at_half_n(tmp_path):
    """S1_half and ST_half are the indices of the first N/2 base samples, which are the design of
    N/2 (Sobol' sequences are nested): a study run at N/2 gives them exactly."""
    full = pd.read_csv(run_study(_ishigami_cfg(512), tmp_path / "n", function=ishigami, plot=False).out / "indices.csv")
    half = run_study(_ishigami_cfg(256), tmp_path / "h", function=ishigami, plot=False).indices
    np.testing.assert_array_equal(full["S1_half"], half["S1"])
    np.testing.assert_array_equal(full["ST_half"], half["ST"])
    moved = (np.abs(full["S1"] - half["S1"]) <= full["S1_conf"]) & (np.abs(full["ST"] - half["ST"]) <= full["ST_conf"])
    assert (full["converged"] == moved).all() and full["converged"].all(), full
    assert full["consistent"].all()


def test_an_output_that_changes_between_the_halves_is_not_converged():
    """An output whose dependence on x2 grows tenfold in the second half of the design: x1's
    share falls from 0.5 at N/2 to ~0.01 at N, far beyond its interval; x3 (no effect) stays put."""
    from musclepipe.studies.sensitivity.design import sample
    from musclepipe.studies.sensitivity.study import Evaluation, analyze_tables, design_of

    cfg = StudyConfig(name="drift", parameters=tuple((f"x{i}", 0.0, 1.0) for i in (1, 2, 3)), outputs=("y",),
                      samples=256, seed=4)
    x = sample(design_of(cfg))
    k = np.where(np.arange(len(x)) < len(x) // 2, 1.0, 10.0)
    y = x[:, 0] + k * x[:, 1]
    ind, _, _ = analyze_tables(cfg, x, Evaluation({(1, 100, 0.0): pd.DataFrame({"y": y, "reason": ""})}))
    ind = ind.set_index("parameter")
    assert abs(ind.loc["x1", "S1_half"] - 0.5) < 0.1 and ind.loc["x1", "S1"] < 0.1, ind
    assert not ind.loc["x1", "converged"], ind
    assert ind.loc["x3", "converged"], ind


def test_impossible_indices_are_warned_about_with_what_they_mean():
    from musclepipe.studies.sensitivity.study import index_warnings

    t = pd.DataFrame([dict(model=1, frequency_hz=100, output="buildup_time_s", parameter="pe_damping", S1=0.71,
                           S1_conf=0.10, ST=0.51, ST_conf=0.05, converged=True, consistent=False),
                      dict(model=1, frequency_hz=100, output="y", parameter="b", S1=1.22, S1_conf=0.5, ST=1.3,
                           ST_conf=0.5, converged=False, consistent=False),
                      dict(model=1, frequency_hz=100, output="y", parameter="c", S1=0.2, S1_conf=0.1, ST=0.25,
                           ST_conf=0.1, converged=True, consistent=True)])
    lines = index_warnings(t)
    assert len(lines) == 3, lines
    assert lines[0].startswith("warning: Model 1, 100 Hz: buildup_time_s / pe_damping: S1 0.71 ± 0.10, ST 0.51 ± 0.05")
    assert "S1 > ST beyond both intervals" in lines[0] and "raise sensitivity.samples" in lines[0]
    assert "(S1 > 1)" in lines[1] and "at most 1" in lines[1]
    assert lines[2].startswith("warning: 1 of 3 indices not converged")


def test_consistent_flags_s1_above_st_beyond_the_intervals_only():
    from musclepipe.studies.sensitivity.design import Design
    from musclepipe.studies.sensitivity.study import _checks

    d = Design(("a",), ((0.0, 1.0),), "sobol", 8)
    h = dict(S1=0.5, ST=0.5)
    assert not _checks(d, dict(S1=0.71, S1_conf=0.10, ST=0.51, ST_conf=0.05), h)["consistent"]
    assert _checks(d, dict(S1=0.71, S1_conf=0.34, ST=0.51, ST_conf=0.24), h)["consistent"]  # intervals overlap
    assert not _checks(d, dict(S1=1.01, S1_conf=0.5, ST=1.2, ST_conf=0.5), h)["consistent"]
    assert not _checks(d, dict(S1=3e-4, S1_conf=1e-4, ST=1e-5, ST_conf=5e-6), h)["consistent"]  # near 0 too


def test_the_shipped_study_varies_the_twitch_as_a_whole_with_enough_samples():
    from musclepipe.studies.sensitivity import load_study
    from musclepipe.studies.sensitivity.limits import check_size

    cfg = load_study("configs/sensitivity-thesis.toml")
    assert cfg.samples >= 256 and cfg.samples & (cfg.samples - 1) == 0
    assert {"twitch_time_scale", "twitch_amplitude_scale"} <= set(cfg.names)
    assert not {"twitch_tau1", "twitch_tau2", "twitch_a1", "twitch_a2"} & set(cfg.names)
    assert check_size(cfg) == 256 * 18 * 4  # 18,432 runs, within the default caps


def test_tendon_and_gain_indices_agree_with_an_independent_estimate(tmp_path):
    """The shipped study's box (Model 1, 100 Hz, N = 64 here): S1 and ST of the tendon stiffness
    and the gain through the CLI's path (SALib, the sweep) against a pick-freeze estimate of our
    own (Saltelli 2010's S1 on centred values, Jansen's ST) on independent uniform random points run with
    summarize_batch; they agree within max(0.03, 2.5 x SALib's interval)."""
    from dataclasses import replace

    import musclepipe as mp
    from musclepipe.studies.sensitivity import load_study

    cfg = replace(load_study("configs/sensitivity-thesis.toml"), models=(1,), frequencies=(100,), samples=64,
                  outputs=("saturation_point_N", "ending_point_mm"), listed=(), path=None, source_sha256=None)
    assert {"twitch_time_scale", "twitch_amplitude_scale"} <= set(cfg.names)
    ours = run_study(cfg, tmp_path / "out", data=tmp_path / "data", jobs=1, plot=False).indices.set_index(
        ["output", "parameter"])
    rng = np.random.default_rng(11)
    lo, hi = np.array([p[1] for p in cfg.parameters]), np.array([p[2] for p in cfg.parameters])
    m = 256
    a, b = lo + (hi - lo) * rng.random((m, len(lo))), lo + (hi - lo) * rng.random((m, len(lo)))
    checked = ("se_stiffness", "newtons_per_gram")
    mats = [a, b]
    for name in checked:
        ab = a.copy()
        ab[:, cfg.names.index(name)] = b[:, cfg.names.index(name)]
        mats.append(ab)
    pts = np.vstack(mats)
    res = mp.summarize_batch(1, [mp.RunSpec(100, 0.0, dict(zip(cfg.names, map(float, row)))) for row in pts])
    for out in cfg.outputs:
        y = np.array([r.row[out] for r in res]).reshape(len(mats), m)
        y = y - np.mean(y[:2])  # centred: the S1 estimator's spread grows with the mean
        fa, fb = y[0], y[1]
        var = np.var(np.r_[fa, fb])
        for k, name in enumerate(checked):
            fab = y[2 + k]
            s1 = np.mean(fb * (fab - fa)) / var
            st = 0.5 * np.mean((fa - fab) ** 2) / var
            row = ours.loc[(out, name)]
            assert abs(s1 - row.S1) <= max(0.03, 2.5 * row.S1_conf), (out, name, s1, row.S1, row.S1_conf)
            assert abs(st - row.ST) <= max(0.03, 2.5 * row.ST_conf), (out, name, st, row.ST, row.ST_conf)


def test_figures_one_per_model_at_page_width(tmp_path):
    """A study of two models draws a figure per model, each 7 in wide (a page inside its
    margins) at 150 dpi, so its 7-pt labels print at 7 pt."""
    from PIL import Image

    from musclepipe.studies.sensitivity.plot import plot_indices

    rows = [dict(model=m, frequency_hz=f, output=o, parameter=p, S1=0.3, S1_conf=0.05, ST=0.35, ST_conf=0.04,
                 blocks_used=64, blocks_dropped=0, converged=p != "b", consistent=True)
            for m in (1, 9) for f in (20, 100) for o in ("y", "z") for p in ("a", "b", "c")]
    paths = plot_indices(pd.DataFrame(rows), tmp_path, "sobol", "t")
    assert [p.name for p in paths] == ["indices-model1.png", "indices-model9.png"]
    for p in paths:
        with Image.open(p) as im:
            assert im.size[0] == 7 * 150 and im.size[1] < 7 * 150, im.size


def test_a_box_that_leaves_the_twitch_is_warned_about_before_anything_runs(tmp_path):
    """+-20 % on twitch_tau1 and twitch_tau2 apart: the warning names the share of the design at
    20 Hz whose per-period mean twitch is <= 0, and comes before the sweep has written a file."""
    raw = {"sensitivity": {"name": "split", "model": 1, "frequency": 20, "samples": 8, "duration": 0.3,
                           "outputs": ["saturation_point_N"],
                           "parameters": {"twitch_tau1": {"relative": 0.2}, "twitch_tau2": {"relative": 0.2}}}}
    seen = []

    def notify(line):
        seen.append((line, (tmp_path / "data").exists()))

    r = run_study(study_from_dict(raw), tmp_path / "out", data=tmp_path / "data", jobs=1, plot=False, notify=notify)
    twitch = [(ln, existed) for ln, existed in seen if "mean twitch" in ln]
    assert len(twitch) == 1 and not twitch[0][1], seen
    share = float(twitch[0][0].split(" is <= 0 at ")[1].split("%")[0]) / 100
    pts = pd.read_csv(r.out / "points.csv")
    assert share > 0.1 and abs(share - (pts["saturation_point_N"] <= 0).mean()) < 0.15, (share, pts)


def test_the_sum_of_s1_has_its_own_interval():
    """Ishigami: sum S1 = (V1 + V2) / V (interactions: V13 / V, 24 %) within its interval, and
    that interval is the bootstrap's of the sum: narrower than the sum of the S1 intervals (the
    S1 share their samples)."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        t = run_study(_ishigami_cfg(1024), d, function=ishigami, plot=False).indices
    s, conf = t["sum_S1"].iloc[0], t["sum_S1_conf"].iloc[0]
    assert (t["sum_S1"] == s).all() and s == pytest.approx(t["S1"].sum(), rel=1e-12)
    assert abs(s - S1_TRUE.sum()) <= conf, (s, conf, S1_TRUE.sum())
    assert 0 < conf < t["S1_conf"].sum()
