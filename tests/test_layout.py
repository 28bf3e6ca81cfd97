"""The kernel's layout is declared once (musclepipe.numerics.layout): what is derived from the
declaration agrees with it."""

import numpy as np

import musclepipe as mp
from musclepipe.model.parameters import BY_NAME
from musclepipe.numerics import kernel, layout, solve
from musclepipe.numerics.working import LANES


def test_the_frame_columns_are_the_declared_ones_in_order():
    df = mp.simulate(5, 100, 0.0, 0.01)
    # without an excitation, every column but the activation part's
    assert list(df.columns) == ["time_s", *(c.name for c in layout.COLUMNS if not c.activation)]
    assert solve.COLUMNS == tuple(c.name for c in layout.COLUMNS)
    # each declared scale is the unit change from the SI name to the frame's
    assert df.total_length_mm.iloc[0] == 1e3 * 0.05 and df.ce_length_mm.iloc[0] == 1e3 * 0.04


def test_every_kernel_parameter_is_a_thesis_parameter():
    assert set(layout.PARAMETERS) <= set(BY_NAME) and len(set(layout.PARAMETERS)) == len(layout.PARAMETERS)


def test_consts_of_takes_each_constant_from_its_declared_source():
    P = np.arange(len(layout.PARAMETERS), dtype=float).reshape(-1, 1) + 100.0
    D = np.arange(layout.ND, dtype=float).reshape(-1, 1) + 1000.0
    c = kernel.consts_of(P, D, 0)
    for field, src, name in layout.CONSTS:
        expected = 100.0 + layout.PARAMETERS.index(name) if src == "P" else 1000.0 + layout.DERIVED.index(name)
        assert getattr(c, field) == expected, field


def test_lane_consts_reads_the_declared_rows():
    W = np.repeat(np.arange(layout.NFIX, dtype=float), LANES)
    c = kernel.lane_consts(W, 3)
    for field, _, _ in layout.CONSTS:
        assert getattr(c, field) == getattr(layout.ROW, f"c_{field}"), field


def test_columns_with_a_row_name_an_existing_row_and_energy_columns_are_flagged():
    for i, col in enumerate(layout.COLUMNS):
        assert (layout.ROW_OF[i] >= 0) == bool(col.row)
        if col.row:
            assert layout.LANE_ROWS[layout.ROW_OF[i]] == col.row
    assert [c.si_name for c in layout.COLUMNS if c.energy] == [
        "work_ce_J", "work_load_J", "dissipated_J", "stored_energy_change_J"]
    # an energy column kept alone still integrates the energy states (work grows)
    df = mp.simulate(1, 100, 0.0, 0.1, columns=["work_ce_J"])
    assert df.work_ce_J.iloc[-1] > 1e-3


def test_every_state_has_its_line_in_each_generated_function():
    from musclepipe.numerics import statecode

    for v in layout.STATES:
        assert f"k1.{v.name} + 2.0 * k2.{v.name}" in statecode.combine.source, v.name
        assert f"W[at({getattr(layout.ROW, v.name)}, j)]" in statecode.checksum.source, v.name
        if not v.energy:
            assert f"s.{v.name} + h * k.{v.name}" in statecode.stage.source, v.name
    assert layout.Rates._fields == (*layout.STATE, "left")
    assert layout.Mech._fields == layout.MECH == tuple(v.name for v in layout.STATES if not v.energy)


def test_the_initial_state_is_the_declared_expression_of_the_parameters():
    from musclepipe.numerics import statecode

    P = (np.arange(len(layout.PARAMETERS), dtype=float) * 0.37 + 1.0).reshape(-1, 1)
    s = statecode.initial_mech(P, 0)
    values = {n: P[i, 0] for i, n in enumerate(layout.PARAMETERS)}
    for v in layout.STATES:
        if not v.energy:
            assert getattr(s, v.name) == eval(v.initial, {}, values), v.name  # noqa: S307 (the declaration)
    # the thesis's: tendons at rest, CE at its initial length, Body3 at 50 mm
    p = np.array([[BY_NAME[n].value] for n in layout.PARAMETERS])
    s = statecode.initial_mech(p, 0)
    assert (s.x1, s.x2, s.x3) == (0.005, 0.045, 0.05)


def test_increments_go_to_the_declared_rows_of_the_present_parts_only():
    from musclepipe.numerics import statecode

    d = tuple(float(i + 1) for i in range(layout.NSTATE + 1))
    for spindle in (kernel.OFF, kernel.ON):
        for energy in (kernel.OFF, kernel.ON):
            parts = layout.Parts(fl=kernel.OFF, spindle=spindle, fv=True, stop=False, reflex=False)
            W = np.zeros(layout.NFIX * LANES)
            statecode.add_increments(W, 2, d, parts, energy)
            for i, v in enumerate(layout.STATES):
                on = (not v.part or len(getattr(parts, v.part)) > 0) and (not v.energy or len(energy) > 0)
                assert W[getattr(layout.ROW, v.name) * LANES + 2] == (d[i] if on else 0.0), (v.name, spindle, energy)
            assert W.sum() == sum(W[getattr(layout.ROW, v.name) * LANES + 2] for v in layout.STATES)


def test_lane_copies_come_from_their_declared_source():
    for (row, src, name), (s, r, lane_row) in zip(layout.LANE_COPIES, layout.COPY_SOURCE):
        assert layout.LANE_ROWS[lane_row] == row
        assert (s, r) == ((0, layout.PARAMETERS.index(name)) if src == "P" else (1, layout.DERIVED.index(name)))
