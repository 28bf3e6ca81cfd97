"""The batch entry point: same numbers as one-by-one runs, failures isolated, chunking."""

import numpy as np
import pytest

import musclepipe as mp
from musclepipe import solve


def test_batch_equals_single_runs_bit_for_bit(monkeypatch):
    monkeypatch.setattr(solve, "BATCH_CHUNK", 2)  # exercise several kernel calls
    specs = [mp.RunSpec(100, 5.0), mp.RunSpec(60, 1.0, {"se_stiffness": 3000}),
             mp.RunSpec(20, 0.0, {"muscle_mass": 0.2}), mp.RunSpec(60, 2.0, {"filter_period": 2e-4}),
             mp.RunSpec(80, 1.0, {"pe_damping": 500.0})]  # 10 substeps, its chunk-mate 1
    results = mp.simulate_batch(4, specs, duration=0.3)
    for spec, res in zip(specs, results):
        assert res.error is None
        ref = mp.simulate(4, spec.frequency, spec.load, 0.3, spec.overrides)
        assert res.frame.attrs["musclepipe"] == ref.attrs["musclepipe"]
        for col in ref.columns:
            np.testing.assert_array_equal(res.frame[col].to_numpy(), ref[col].to_numpy())


def test_batch_isolates_a_diverging_run():
    specs = [mp.RunSpec(100, 0.0), mp.RunSpec(100, 0.0, {"pe_damping": 500.0}), mp.RunSpec(40, 0.0)]
    res = mp.simulate_batch(1, specs, duration=0.2, substeps=1)
    assert res[0].frame is not None and res[2].frame is not None
    assert res[1].frame is None and "diverged" in res[1].error and "pe_damping=500" in res[1].error
    np.testing.assert_array_equal(res[2].frame.se_force_N, mp.simulate(1, 40, duration=0.2, substeps=1).se_force_N)


def test_batch_rejects_bad_specs_before_running():
    with pytest.raises(mp.InputError, match="frequency"):
        mp.simulate_batch(4, [mp.RunSpec(100, 1.0), mp.RunSpec(55, 1.0)])
