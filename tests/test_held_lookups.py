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
from musclepipe.model.relations import FL_FACTOR, FV_VELOCITY_CM_S, THESIS_RELATIONS, Relations, fv
from musclepipe.numerics import parts
from musclepipe.numerics.layout import NFIX, ROW, Geometry
from musclepipe.numerics.tables import kernel_tables
from musclepipe.numerics.working import LANES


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


def _lane(frequency, relations=THESIS_RELATIONS):
    """Lane 0 of a working array W holding the frequency's fl table, and its geometry."""
    t = kernel_tables(relations, [frequency])
    geo = Geometry(NFIX, t.fl.shape[2], NFIX + t.fl.shape[1] * t.fl.shape[2], t.fv.shape[2])
    W = np.zeros((geo.fv0 + t.fv.shape[1] * geo.fv_stride) * LANES)
    W[ROW.fl_n * LANES], W[ROW.fl_x0 * LANES], W[ROW.fl_xn * LANES] = t.fl_n[0], *t.fl_bounds[0]
    for f in range(t.fl.shape[1]):
        for q in range(t.fl.shape[2]):
            W[(geo.fl0 + f * geo.fl_stride + q) * LANES] = t.fl[0, f, q]
    return W, geo


@pytest.mark.parametrize("frequency", [100, 60, 20])
def test_held_fl_piece_is_the_full_lookup_while_inside_and_flags_leaving(frequency):
    """For ratios r0 inside, at and outside [0.6, 1.4], and r near and far from r0: fl_held on
    fl_segment(r0) gives fl_full(r) bit for bit unless it flags r as outside the piece, and it
    flags exactly the r outside the piece's range."""
    W, geo = _lane(frequency)
    r0s = np.concatenate([np.linspace(0.5, 1.5, 401), [0.6, 0.7, 1.0, 1.3999999999, 1.4, np.nextafter(1.4, 2.0)]])
    kept = {"node pair": 0, "zero": 0}
    flagged = 0
    for r0 in r0s:
        seg = parts.fl_segment(r0, W, 0, geo)
        for d in (0.0, 1e-9, -1e-9, 1e-4, -1e-4, 0.013, -0.013, 0.07, -0.07, 0.2, -0.2):
            r = r0 + d
            value, left = parts.fl_held(r, seg)
            assert left == (0.0 if seg[5] <= r < seg[6] else 1.0), (r0, r)
            if left == 0.0:
                assert value == parts.fl_full(r, W, 0, geo), (r0, r)  # bit for bit
                kept["node pair" if 0.6 <= r <= 1.4 else "zero"] += 1
            else:
                flagged += 1
    assert kept["node pair"] > 2000 and kept["zero"] > 200 and flagged > 500, (kept, flagged)
    # the zero pieces end exactly where fl's range begins and ends
    assert parts.fl_held(0.6, parts.fl_segment(0.5, W, 0, geo))[1] == 1.0
    assert parts.fl_held(1.4, parts.fl_segment(1.5, W, 0, geo))[1] == 1.0
    assert parts.fl_held(np.nextafter(1.4, 2.0), parts.fl_segment(1.5, W, 0, geo)) == (0.0, 0.0)


def test_thesis_fl_full_lookup_is_the_uniform_grid_formula():
    """On the thesis's equally spaced nodes the table lookup is s = (r - 0.6) * 10, clamped to
    7.999999999, lo + (s - i) (hi - lo): the same floating-point operations, so the same bits."""
    W, geo = _lane(100)
    y = FL_FACTOR[100]
    for r in np.concatenate([np.linspace(0.6, 1.4, 2001), [0.7, 1.3999999999, 1.4]]):
        s = min((r - 0.6) * 10.0, 7.999999999)
        i = int(s)
        assert parts.fl_full(r, W, 0, geo) == y[i] + (s - i) * (y[i + 1] - y[i]), r
    assert parts.fl_full(0.5999999, W, 0, geo) == 0.0 and parts.fl_full(1.4000001, W, 0, geo) == 0.0


def test_uneven_fl_nodes_held_piece_and_full_lookup_agree_with_numpy():
    """A user fl table with uneven nodes: the full lookup is the numpy interpolation, the held
    piece gives its bits while inside."""
    x = (0.5, 0.65, 0.9, 1.0, 1.05, 1.3, 1.6)
    y = (0.0, 0.3, 0.8, 1.0, 0.99, 0.6, 0.0)
    rel = Relations({**THESIS_RELATIONS.fv}, {**THESIS_RELATIONS.fl, 100: (x, y)}, source="test")
    W, geo = _lane(100, rel)
    rs = np.linspace(0.4, 1.7, 1301)
    full = np.array([parts.fl_full(r, W, 0, geo) for r in rs])
    np.testing.assert_allclose(full, rel.fl_factor(100, rs), rtol=0, atol=1e-15)
    assert full[rs > 1.6].max() == 0.0 and full[rs < 0.5].max() == 0.0 and full.max() > 0.99
    for r0 in rs:
        seg = parts.fl_segment(r0, W, 0, geo)
        for d in (0.0, 0.01, -0.01, 0.1):
            value, left = parts.fl_held(r0 + d, seg)
            if left == 0.0:
                assert value == parts.fl_full(r0 + d, W, 0, geo)


@pytest.mark.parametrize("frequency, load", [(100, 5.0), (60, 30.0)])
def test_a_stale_held_fl_piece_changes_no_number(frequency, load):
    """fl at a sample hit (the fl and CE force columns) comes from the held piece only while the
    CE length is on it: a run resumed every 40 samples with a wrong piece held (that of a CE
    length 0.15 Lo longer) gives every column of the uninterrupted run, bit for bit."""
    from musclepipe.numerics import lanes, solve
    from musclepipe.numerics.options import options_of

    opts = options_of(None, duration=0.2)
    setup, spec, p, n = solve.prepare_single(4, frequency, load, None, opts)
    args, _ = solve.kernel_inputs(setup, [spec], [p], None, n, opts.columns)
    geo = lanes.geometry(int(p["filter_taps"]), args[2])

    def run(span):
        out = np.empty((1, len(opts.columns), span.k_end - span.k_begin))
        lanes.run_lanes(*args[:5], args[5]._replace(out=out), span)
        return out[0]

    whole = run(solve.new_span(args, 0, n))
    span, parts_ = solve.new_span(args, 0, 0), []
    for k0 in range(0, n, 40):
        if k0 > 0:  # hold the piece of another CE length
            W = span.W
            r = (W[ROW.x2 * LANES] - W[ROW.x1 * LANES]) * W[ROW.c_inv_lo * LANES]
            seg = parts.fl_segment(0.65 if r >= 1.0 else 1.35, W, 0, geo)
            for row, value in zip((ROW.fl_a, ROW.fl_k, ROW.fl_o, ROW.fl_lo, ROW.fl_d, ROW.fl_start, ROW.fl_end), seg):
                W[row * LANES] = value
            assert not seg[5] <= r < seg[6]
        parts_.append(run(span._replace(k_begin=k0, k_end=min(n, k0 + 40))))
    np.testing.assert_array_equal(np.concatenate(parts_, axis=1), whole)
