"""The kernel's held fv and fl node pairs (musclepipe.numerics.lanes) give the full lookups' numbers.

fv is evaluated once per sample on the node pair held from the last sample and picked again
when the filtered velocity leaves it; fl in the RK4 stages uses the pair held for the interval,
and a lane whose CE length left it is redone with the full lookup.  These tests compare both
with independent references: the numpy lookup of :mod:`musclepipe.model.relations` at every sample,
and the kernel's own full fl lookup on values inside and outside the held pair.
"""

import numpy as np
import pytest

import musclepipe as mp
from musclepipe.model.relations import FL_FACTOR, FV_VELOCITY_CM_S, fv
from musclepipe.numerics import kernel


@pytest.mark.parametrize("model,frequency,load", [(4, 100, 0.5), (4, 60, 0.0), (4, 80, 0.0), (2, 100, 0.0), (4, 100, 30.0)])
def test_held_fv_is_the_lookup_at_every_sample(model, frequency, load):
    df = mp.simulate_batch(model, [mp.RunSpec(frequency, load)], 2.0,
                           columns=["ce_velocity_filtered_cm_s", "fv_factor"])[0].frame
    v = df.ce_velocity_filtered_cm_s.to_numpy()
    np.testing.assert_allclose(df.fv_factor.to_numpy(), fv(frequency, v), rtol=0, atol=1e-12)
    # the velocity crossed nodes (30 N: lengthening past the last node), so pairs were picked again
    pairs = np.unique(np.searchsorted(FV_VELOCITY_CM_S[frequency], v))
    assert len(pairs) >= 3, pairs


def test_held_fv_alone_equals_in_a_batch():
    """The lone-run path (a run alone) and a block of runs pick pairs the same way."""
    specs = [mp.RunSpec(100, load) for load in (0.5, 2.0, 5.0)]
    batch = mp.simulate_batch(4, specs, 1.0, columns=["fv_factor"])
    for spec, res in zip(specs, batch):
        alone = mp.simulate(4, spec.frequency, spec.load, 1.0, columns=["fv_factor"])
        np.testing.assert_array_equal(res.frame.fv_factor.to_numpy(), alone.fv_factor.to_numpy())


def _consts(frequency):
    c = [0.0] * (kernel.C_FL + 9)
    c[kernel.C_FL:] = [float(v) for v in FL_FACTOR[frequency]]
    return tuple(c)


@pytest.mark.parametrize("frequency", [100, 60, 20])
def test_held_fl_piece_is_the_full_lookup_while_inside_and_flags_leaving(frequency):
    """For ratios r0 inside, at and outside [0.6, 1.4], and r near and far from r0: _fl_held on
    fl_segment(r0) gives _fl(r) bit for bit unless it flags r as outside the piece, and it flags
    exactly the r outside the piece's range."""
    c = _consts(frequency)
    r0s = np.concatenate([np.linspace(0.5, 1.5, 401), [0.6, 0.7, 1.0, 1.3999999999, 1.4, np.nextafter(1.4, 2.0)]])
    kept = {"node pair": 0, "zero": 0}
    flagged = 0
    for r0 in r0s:
        seg = kernel.fl_segment(r0, c)
        for d in (0.0, 1e-9, -1e-9, 1e-4, -1e-4, 0.013, -0.013, 0.07, -0.07, 0.2, -0.2):
            r = r0 + d
            value, left = kernel._fl_held(r, seg)
            s = (r - 0.6) * 10.0
            assert left == (0.0 if seg[3] <= s < seg[4] else 1.0), (r0, r)
            if left == 0.0:
                assert value == kernel._fl(r, c), (r0, r)  # bit for bit
                kept["node pair" if 0.6 <= r <= 1.4 else "zero"] += 1
            else:
                flagged += 1
    assert kept["node pair"] > 2000 and kept["zero"] > 200 and flagged > 500, (kept, flagged)
    # the zero pieces end exactly where _fl's range begins and ends
    assert kernel._fl_held(0.6, kernel.fl_segment(0.5, c))[1] == 1.0
    assert kernel._fl_held(1.4, kernel.fl_segment(1.5, c))[1] == 1.0
    assert kernel._fl_held(np.nextafter(1.4, 2.0), kernel.fl_segment(1.5, c)) == (0.0, 0.0)
