"""The batch entry point: same numbers as one-by-one runs, failures isolated, chunking."""

import numpy as np
import pytest

import musclepipe as mp
from musclepipe.numerics import lanes, solve


def _same_as_alone(model, specs, duration, **kw):
    results = mp.simulate_batch(model, specs, duration=duration, **kw)
    for spec, res in zip(specs, results):
        assert res.error is None
        ref = mp.simulate(model, spec.frequency, spec.load, duration, spec.overrides, **kw)
        assert res.frame.attrs["musclepipe"] == ref.attrs["musclepipe"]
        assert list(res.frame.columns) == list(ref.columns)
        for col in ref.columns:
            np.testing.assert_array_equal(res.frame[col].to_numpy(), ref[col].to_numpy(), err_msg=f"{spec} {col}")


def test_batch_equals_single_runs_bit_for_bit(monkeypatch):
    """Twenty-one runs: a full block of LANES and a short one, per-lane step counts (pe_damping
    500 takes 10 substeps beside 1), a 60 Hz train off the sample grid, and a second sample
    clock and filter length (their own kernel calls)."""
    monkeypatch.setattr(solve, "CHUNK_BYTES", 1)  # one LANES block per kernel call
    specs = [mp.RunSpec(100, 5.0), mp.RunSpec(60, 1.0, {"se_stiffness": 3000}),
             mp.RunSpec(20, 0.0, {"muscle_mass": 0.2}), mp.RunSpec(60, 2.0, {"filter_period": 2e-4}),
             mp.RunSpec(80, 1.0, {"pe_damping": 500.0}), mp.RunSpec(40, 3.0, {"filter_taps": 250}),
             *[mp.RunSpec(f, load) for f in (100, 60, 40, 80, 20) for load in (0.5, 7.0, 12.0)]]
    assert len(specs) > lanes.LANES + 2
    _same_as_alone(4, specs, 0.3)


@pytest.mark.parametrize("model, duration, kw", [
    (7, 0.6, {}),  # Ia changes each lane's stimulus train differently
    (7, 0.6, {"reflex_phase": mp.ReflexPhase.INTEGRATED}),
    (8, 0.4, {}),
    (9, 1.1, {}),  # the release, inside a sample interval for release_time=0.50005
    (1, 0.3, {"twitch": True}),
])
def test_lanes_do_not_depend_on_their_neighbours(model, duration, kw):
    specs = [mp.RunSpec(f, load, o) for f, load, o in [
        (60, 5.0, {}), (40, 25.0, {}), (100, 0.0, {}), (20, 5.0, {}), (60, 10.0, {"release_time": 0.50005}),
        (80, 2.0, {"spindle_pe_damping": 0.0}), (40, 10.0, {}), (100, 3.0, {"reflex_length_gain": 20.0}),
        (60, 1.0, {})]]
    _same_as_alone(model, specs, duration, **kw)


@pytest.mark.parametrize("model", [4, 8])
def test_a_last_block_of_one_run_equals_the_run_alone(model):
    """LANES + 1 runs: the last block holds one lane, which takes a run alone's paths (its columns
    written straight to its rows, its own state rows saved) at lane 0 of a block past the first."""
    specs = [mp.RunSpec((20, 60, 100)[i % 3], 0.5 * i, {"pe_damping": 500.0} if i == lanes.LANES else {})
             for i in range(lanes.LANES + 1)]
    _same_as_alone(model, specs, 0.15)


def test_columns_keeps_what_is_asked_bit_for_bit():
    full = mp.simulate(6, 60, 5.0, 0.2)
    part = mp.simulate_batch(6, [mp.RunSpec(60, 5.0)], 0.2, columns=["se_force_N", "ce_length_mm"])[0].frame
    assert list(part.columns) == ["time_s", "ce_length_mm", "se_force_N"]  # frame order, time always
    for col in part.columns:
        np.testing.assert_array_equal(part[col].to_numpy(), full[col].to_numpy())
    with pytest.raises(mp.InputError, match="unknown column 'se_force'; did you mean se_force_N"):
        mp.simulate(6, 60, 5.0, 0.2, columns=["se_force"])


@pytest.mark.parametrize("model", [4, 8, 9])
def test_each_column_alone_in_a_block_equals_the_full_run(model):
    """Only the kept columns are computed (musclepipe.numerics.lanes._gather): each column kept alone by a
    block of runs gives the full single run's numbers, bit for bit, for every column (the energy
    columns switch the energy states on; the fl, spindle and release paths are all there)."""
    specs = [mp.RunSpec(100, 5.0, {"release_time": 0.05}), mp.RunSpec(60, 1.0, {"release_time": 0.05005}),
             mp.RunSpec(40, 8.0)]
    full = [mp.simulate(model, s.frequency, s.load, 0.1, s.overrides) for s in specs]
    for col in solve.COLUMNS:
        if col not in full[0]:  # the activation part's column: NaN without an excitation
            assert mp.simulate(model, 100, 5.0, 0.01, columns=[col])[col].isna().all()
            continue
        part = mp.simulate_batch(model, specs, 0.1, columns=[col])
        for ref, res in zip(full, part):
            assert list(res.frame.columns) == ["time_s", col]
            np.testing.assert_array_equal(res.frame[col].to_numpy(), ref[col].to_numpy(), err_msg=f"{res.spec} {col}")
    none = mp.simulate_batch(model, specs, 0.1, columns=[])
    assert [list(r.frame.columns) for r in none] == [["time_s"]] * 3
    np.testing.assert_array_equal(none[0].frame.time_s.to_numpy(), full[0].time_s.to_numpy())


def test_batch_isolates_a_diverging_run():
    specs = [mp.RunSpec(100, 0.0), mp.RunSpec(100, 0.0, {"pe_damping": 500.0}), mp.RunSpec(40, 0.0)]
    res = mp.simulate_batch(1, specs, duration=0.2, substeps=1)
    assert res[0].frame is not None and res[2].frame is not None
    assert res[1].frame is None and "diverged" in res[1].error and "pe_damping=500" in res[1].error
    np.testing.assert_array_equal(res[2].frame.se_force_N, mp.simulate(1, 40, duration=0.2, substeps=1).se_force_N)


def test_batch_rejects_bad_specs_before_running():
    with pytest.raises(mp.InputError, match="frequency"):
        mp.simulate_batch(4, [mp.RunSpec(100, 1.0), mp.RunSpec(55, 1.0)])
