"""The kernel's layout is declared once (musclepipe.numerics.layout): what is derived from the
declaration agrees with it."""

import numpy as np

import musclepipe as mp
from musclepipe.model.parameters import BY_NAME
from musclepipe.numerics import kernel, layout, solve
from musclepipe.numerics.working import LANES


def test_the_frame_columns_are_the_declared_ones_in_order():
    df = mp.simulate(5, 100, 0.0, 0.01)
    assert list(df.columns) == ["time_s", *(c.name for c in layout.COLUMNS)]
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
