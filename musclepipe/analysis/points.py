"""From the sweep dataset to the thesis's quantities and the comparison with its tables.

``analyze``: the saturation and ending points (§5.1, mid-ripple of the steady state) of every
summarised run, read from ``DIR/summary`` in one dataset read (the workers computed them at full
resolution when the runs finished, :mod:`musclepipe.pipeline.summaries`), written to
``DIR/processed/points.parquet``.  ``compare``: the thesis's Tables 5.1-5.5
(``musclepipe/model/data/thesis_tables.csv``) joined with the points of the runs that are the
thesis's own (its parameters, protocol and duration).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from musclepipe.analysis.tables import compare_rows
from musclepipe.errors import InputError
from musclepipe.model.catalogue import MODELS
from musclepipe.model.parameters import THESIS
from musclepipe.pipeline import write_parquet
from musclepipe.pipeline.summaries import read_summaries

POINTS = Path("processed") / "points.parquet"
_CONFIG = ["run_id", "model", "frequency_hz", "load_N", "duration_s", "protocol", "substeps"]
_POINTS = ["saturation_point_N", "ending_point_mm"]


def _protocol(names: pd.Series) -> pd.DataFrame:
    """Protocol.name ("held-then-free+single-twitch+integrated-phase") -> end, stimulation,
    reflex_phase, as ``simulate``'s metadata spells them."""
    parts = names.str.split("+")
    return pd.DataFrame({
        "end": parts.str[0].str.replace("-", "_"),
        "stimulation": np.where(names.str.contains("single-twitch", regex=False), "single_twitch", "tetanus"),
        "reflex_phase": np.where(names.str.contains("integrated-phase", regex=False), "integrated", "product"),
    }, index=names.index)


def _changed(frame: pd.DataFrame) -> tuple[pd.Series, pd.Series]:
    """Per row: the parameters that differ from the thesis (JSON), and whether there are none."""
    thesis = {p.name: p.value for p in THESIS}
    names = [n for n in thesis if n in frame.columns]
    values = frame[names].to_numpy()
    diff = values != np.array([thesis[n] for n in names])
    changed = [json.dumps({names[j]: float(values[i, j]) for j in np.flatnonzero(row)}, sort_keys=True)
               if row.any() else "{}" for i, row in enumerate(diff)]
    return pd.Series(changed, index=frame.index), pd.Series(~diff.any(axis=1), index=frame.index)


def analyze(data: str | Path) -> pd.DataFrame:
    """One row per summarised run: its config and its saturation (N) and ending (mm) points."""
    data = Path(data)
    table = read_summaries(data)
    if table is None or table.num_rows == 0:
        raise InputError(f"no run summaries under {str(data / 'summary')!r}; run `musclepipe sweep` first")
    frame = table.to_pandas()
    points = frame[_CONFIG].copy()
    points = pd.concat([points, _protocol(frame.protocol)], axis=1)
    points["changed_parameters"], points["thesis_parameters"] = _changed(frame)
    for c in _POINTS:
        points[c] = frame[c]
    points = points.sort_values("run_id", ignore_index=True)
    out = data / POINTS
    out.parent.mkdir(parents=True, exist_ok=True)
    write_parquet(pa.Table.from_pandas(points, preserve_index=False), out)
    return points


def _thesis_run(points: pd.DataFrame, model: int, frequency: int) -> pd.Series | None:
    m = MODELS[model]
    sel = points[(points.model == model) & (points.frequency_hz == frequency) & points.thesis_parameters
                 & (points.end == m.end.name.lower()) & (points.stimulation == "tetanus")
                 & (points.duration_s == m.duration_s)]
    return None if sel.empty else sel.sort_values("run_id").iloc[0]


def compare(data: str | Path) -> pd.DataFrame:
    """Thesis | reproduced | deviation | tolerance | verdict for every table cell."""
    path = Path(data) / POINTS
    if not path.exists():
        raise InputError(f"{str(path)!r} not found; run `musclepipe analyze --data {data}` first")
    points = pd.read_parquet(path)
    quantity_column = {"saturation_point": "saturation_point_N", "ending_point": "ending_point_mm"}

    def lookup(model, frequency, quantity):
        run = _thesis_run(points, model, frequency)
        if run is None:
            return None, None
        return float(run[quantity_column[quantity]]), run.run_id

    return pd.DataFrame(compare_rows(lookup))
