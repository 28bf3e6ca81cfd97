"""From the sweep dataset to the thesis's quantities and the comparison with its tables.

``analyze``: the saturation and ending points (§5.1, mid-ripple of the steady state) of every
complete run, read from ``DIR/summary`` in one dataset read (the workers computed them at full
resolution when the runs finished, :mod:`musclepipe.pipeline.summaries`), written to
``DIR/processed/points.parquet`` with the digest of the dataset's state it was made from
(:func:`musclepipe.pipeline.store.complete_state`).  ``compare`` recomputes that digest and
refuses points that no longer match the dataset (runs removed, recomputed or added since, a
damaged file quarantined, an ``analyze`` that failed after an earlier one succeeded).  ``compare``: the thesis's Tables 5.1-5.5
(``musclepipe/model/data/thesis_tables.csv``) joined with the points of the runs that are the
thesis's own (its parameters, protocol and duration).
"""

from __future__ import annotations

import json
from functools import reduce
from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.compute as pc

from musclepipe.errors import InputError
from musclepipe.model.catalogue import MODELS
from musclepipe.model.parameters import THESIS
from musclepipe.numerics.arrow_arrays import array
from musclepipe.pipeline import read_metadata, write_parquet
from musclepipe.pipeline.io import read_table
from musclepipe.pipeline.store import complete_state
from musclepipe.pipeline.summaries import read_summaries

if TYPE_CHECKING:  # analyze's command never loads it: the points are made in Arrow
    import pandas as pd

POINTS = Path("processed") / "points.parquet"
_CONFIG = ["run_id", "model", "frequency_hz", "load_N", "duration_s", "protocol", "substeps"]
_POINTS = ["saturation_point_N", "ending_point_mm"]


def _protocol(name: str) -> tuple[str, str, str]:
    """Protocol.name ("held-then-free+single-twitch+integrated-phase") -> (end, stimulation,
    reflex_phase), as ``simulate``'s metadata spells them."""
    return (name.split("+")[0].replace("-", "_"), "single_twitch" if "single-twitch" in name else "tetanus",
            "integrated" if "integrated-phase" in name else "product")


def _changed(table: pa.Table) -> tuple[pa.Array, pa.Array]:
    """Per row: the parameters that differ from the thesis (JSON), and whether there are none
    (a null or NaN parameter differs)."""
    thesis = {p.name: p.value for p in THESIS}
    names = [n for n in thesis if n in table.column_names]
    n = table.num_rows
    # Arrow scalars, not Python values: pyarrow converts those with pa.scalar, which imports pandas
    true = array([True], pa.bool_())[0]
    differs = [pc.fill_null(pc.not_equal(table.column(k), array([thesis[k]], pa.float64())[0]), true) for k in names]
    if not differs:
        return array(["{}"] * n, pa.string()), array([True] * n, pa.bool_())
    anything = reduce(pc.or_, differs)
    rows = pc.indices_nonzero(anything)
    changed = ["{}"] * n
    if len(rows):
        values = [table.column(k).take(rows).to_pylist() for k in names]
        flags = [d.take(rows).to_pylist() for d in differs]
        for r, i in enumerate(rows.to_pylist()):
            changed[i] = json.dumps({k: float("nan") if v[r] is None else float(v[r])
                                     for k, v, f in zip(names, values, flags) if f[r]}, sort_keys=True)
    return array(changed, pa.string()), pc.invert(anything)


def points_table(data: str | Path) -> pa.Table:
    """:func:`analyze`'s points as a ``pyarrow.Table``, written to ``DIR/processed/points.parquet``
    (what ``musclepipe analyze`` runs: no pandas on its path)."""
    data = Path(data)
    done, digest = complete_state(data)  # before the read: a change meanwhile makes the file stale
    table = read_summaries(data)
    if table is not None:
        table = table.filter(pc.is_in(table.column("run_id"), value_set=array(sorted(done), pa.string())))
    if table is None or table.num_rows == 0:
        try:
            (data / POINTS).unlink(missing_ok=True)  # it describes runs that are gone
        except OSError:
            pass  # a read-only disk: compare refuses it anyway (its digest no longer matches)
        raise InputError(f"no complete runs under {str(data)!r} (summary rows under {str(data / 'summary')!r}, "
                         f"with their traces where the sweep keeps them); run `musclepipe sweep` first")
    protocols = table.column("protocol").to_pylist()
    kinds = {name: _protocol(name) for name in set(protocols)}
    parts = list(zip(*(kinds[name] for name in protocols)))
    changed, thesis = _changed(table)
    columns = {c: table.column(c) for c in _CONFIG}
    columns.update((c, array(list(v), pa.string())) for c, v in zip(("end", "stimulation", "reflex_phase"), parts))
    columns.update(changed_parameters=changed, thesis_parameters=thesis)
    columns.update((c, table.column(c)) for c in _POINTS)
    points = pa.table(columns).sort_by("run_id")
    write_parquet(points, data / POINTS, {"inputs": {"digest": digest, "runs": len(done)}})  # atomic, makes the folder
    return points


def analyze(data: str | Path) -> pd.DataFrame:
    """One row per complete run: its config and its saturation (N) and ending (mm) points.  The
    file records the digest of the runs it was made from (what :func:`compare` checks); an old
    points file that no longer matches is removed when there is nothing to analyse."""
    return points_table(data).to_pandas()


def read_points(data: str | Path) -> pd.DataFrame:
    """``DIR/processed/points.parquet``, refused (one-line :class:`InputError`) when it is missing
    or when the dataset's complete runs are no longer those it was made from."""
    path = Path(data) / POINTS
    again = f"run `musclepipe analyze --data {data}` first"
    if not path.exists():
        raise InputError(f"{str(path)!r} not found; {again}")
    table = read_table(path)
    recorded = read_metadata(table).get("inputs", {})
    done, digest = complete_state(Path(data))
    if recorded.get("digest") != digest:
        made = f"made from {recorded['runs']} complete runs" if "runs" in recorded else "made without a record of its runs"
        raise InputError(f"{str(path)!r} is stale: {made}, the dataset now has {len(done)} with other "
                         f"contents; {again}")
    return table.to_pandas()


def _thesis_run(points: pd.DataFrame, model: int, frequency: int) -> pd.Series | None:
    m = MODELS[model]
    sel = points[(points.model == model) & (points.frequency_hz == frequency) & points.thesis_parameters
                 & (points.end == m.end.name.lower()) & (points.stimulation == "tetanus")
                 & (points.duration_s == m.duration_s)]
    return None if sel.empty else sel.sort_values("run_id").iloc[0]


def compare(data: str | Path) -> pd.DataFrame:
    """Thesis | reproduced | deviation | tolerance | verdict for every table cell."""
    import pandas as pd

    from musclepipe.analysis.tables import compare_rows  # the thesis's tables: not needed by analyze

    points = read_points(data)
    quantity_column = {"saturation_point": "saturation_point_N", "ending_point": "ending_point_mm"}

    def lookup(model, frequency, quantity):
        run = _thesis_run(points, model, frequency)
        if run is None:
            return None, None
        return float(run[quantity_column[quantity]]), run.run_id

    return pd.DataFrame(compare_rows(lookup))
