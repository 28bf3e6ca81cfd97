"""summarize_batch: the summary rows straight from the kernel's output are those of
summarize(simulate(...)) run by run, bit for bit, on every model, protocol and odd parameters."""

from __future__ import annotations

import math

import pytest

from musclepipe.errors import InputError
from musclepipe.model.catalogue import End
from musclepipe.model.protocols import ReflexPhase
from musclepipe.numerics.batch_summary import summarize_batch
from musclepipe.numerics.solve import RunSpec, simulate
from musclepipe.numerics.summary import summarize

ODD = {"se_stiffness": 2345.5, "pe_damping": 37.25}
CASES = [  # model, specs, duration, options
    (1, [RunSpec(20), RunSpec(100, 0.0, ODD)], 0.35, {}),
    (2, [RunSpec(40, 1.5), RunSpec(80, 3.25, {"muscle_mass": 0.0123})], 0.3, {}),
    (4, [RunSpec(f, load) for f in (20, 60, 100) for load in (0.0, 2.75, 9.0)] + [RunSpec(60, 4.0, ODD)], 0.4, {}),
    (4, [RunSpec(100, 3.0), RunSpec(20, 1.0)], 0.25, {"twitch": True}),
    (5, [RunSpec(60), RunSpec(100, 0.0, {"twitch_tau1": 0.021})], 0.3, {}),
    (6, [RunSpec(60, 2.0), RunSpec(100, 5.0, ODD)], 0.3, {}),
    (7, [RunSpec(40, 2.0), RunSpec(100, 6.0, {"reflex_velocity_gain": 0.7})], 0.3, {}),
    (7, [RunSpec(60, 3.0)], 0.3, {"reflex_phase": ReflexPhase.INTEGRATED}),
    (8, [RunSpec(80, 1.0), RunSpec(100, 4.5, {"spindle_se_stop_length": 0.0003})], 0.3, {}),
    (9, [RunSpec(100, load, {"release_time": 0.25}) for load in (2.0, 7.5, 30.0)] + [RunSpec(40, 3.0)], 0.4, {}),
    (4, [RunSpec(100, 2.0, {"release_time": 0.2})], 0.35, {"end": End.HELD_THEN_FREE}),
    (4, [RunSpec(60, 1.0, {"filter_period": 2e-4}), RunSpec(60, 1.0)], 0.3, {"substeps": 3}),
]


def same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("model,specs,duration,options", CASES)
def test_rows_are_summarize_of_simulate_bit_for_bit(model, specs, duration, options):
    got = summarize_batch(model, specs, duration, **options)
    assert [r.spec.frequency for r in got] == [int(s.frequency) for s in specs]  # the order of specs
    for spec, r in zip(specs, got):
        want = summarize(simulate(model, spec.frequency, spec.load, duration, spec.overrides, **options))
        assert r.error is None and list(r.row) == list(want)
        diff = {k: (r.row[k], want[k]) for k in want if not same(r.row[k], want[k])}
        assert not diff, diff


def test_a_diverged_run_fails_alone_and_bad_input_is_an_input_error():
    got = summarize_batch(4, [RunSpec(100, 2.0), RunSpec(100, 2.0, {"pe_damping": 500.0})], 0.1, substeps=1)
    assert got[0].row is not None and got[0].error is None
    assert got[1].row is None and "diverged" in got[1].error
    # a diverged run between two others in the kernel call (its runs go by frequency): their
    # rows, computed together, are still each its own run's
    specs = [RunSpec(100, 3.5), RunSpec(60, 2.0, {"pe_damping": 500.0}), RunSpec(20, 2.0)]
    got = summarize_batch(4, specs, 0.1, substeps=1)
    assert got[1].row is None and "diverged" in got[1].error
    for spec, r in zip(specs[::2], got[::2]):
        want = summarize(simulate(4, spec.frequency, spec.load, 0.1, substeps=1))
        assert list(r.row) == list(want) and all(same(r.row[k], want[k]) for k in want)
    with pytest.raises(InputError, match="frequency"):
        summarize_batch(4, [RunSpec(33)], 0.1)


@pytest.mark.parametrize("model", [4, 9])
def test_without_energy_the_rows_are_the_same_but_the_energy_residual(model):
    """``energy=False`` (``[sweep.output] energy = false``) leaves the energy terms out of the
    kernel: every other column keeps its bits, the residual is NaN."""
    specs = [RunSpec(f, load) for f in (20, 100) for load in (0.0, 4.0)]
    with_energy = summarize_batch(model, specs, 0.3)
    without = summarize_batch(model, specs, 0.3, energy=False)
    for a, b in zip(with_energy, without):
        assert a.row["energy_residual"] < 1e-5 and math.isnan(b.row["energy_residual"])
        assert list(a.row) == list(b.row)
        assert all(same(a.row[k], b.row[k]) for k in a.row if k != "energy_residual")
