"""The kernel's held fv and fl node pairs (musclepipe.lanes) give the full lookups' numbers.

fv is evaluated once per sample on the node pair held from the last sample and picked again
when the filtered velocity leaves it; fl in the RK4 stages uses the pair held for the interval,
and a lane whose CE length left it is redone with the full lookup.  These tests compare both
with independent references: the numpy lookup of :mod:`musclepipe.relations` at every sample,
and the kernel's own full fl lookup on values inside and outside the held pair.
"""

import numpy as np
import pytest

import musclepipe as mp
from musclepipe import kernel
from musclepipe.relations import FL_FACTOR, FV_VELOCITY_CM_S, fv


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
def test_held_fl_pair_is_the_full_lookup_while_inside_and_flags_leaving(frequency):
    c = _consts(frequency)
    r0s = np.concatenate([np.linspace(0.5, 1.5, 401), [0.6, 0.7, 1.0, 1.3999999999, 1.4]])
    inside_checked = left_checked = 0
    for r0 in r0s:
        seg = kernel.fl_segment(r0, c)
        for d in (0.0, 1e-9, -1e-9, 1e-4, -1e-4, 0.013, -0.013, 0.07, -0.07, 0.2, -0.2):
            r = r0 + d
            value, left = kernel._fl_held(r, seg)
            full = kernel._fl(r, c)
            in_range = 0.6 <= r <= 1.4
            same_pair = in_range and kernel.fl_segment(r, c)[0] == seg[0] and (r - 0.6) * 10.0 < seg[3]
            if left == 0.0:
                assert value == full, (r0, r)  # bit for bit
                inside_checked += 1
            else:
                assert in_range and not same_pair, (r0, r)
                left_checked += 1
            if in_range and not same_pair:
                assert left == 1.0, (r0, r)
    assert inside_checked > 2000 and left_checked > 500
