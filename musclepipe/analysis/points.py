"""From the sweep dataset to the thesis's quantities and the comparison with its tables.

``analyze``: saturation and ending points (§5.1, mid-ripple of the steady state) of every
complete run, written to ``DIR/processed/points.parquet``.  ``compare``: the thesis's Tables
5.1-5.5 (``musclepipe/model/data/thesis_tables.csv``) joined with the points of the runs that are the
thesis's own (its parameters, protocol and duration, every sample kept).
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from musclepipe.analysis.tables import compare_rows
from musclepipe.errors import InputError
from musclepipe.model.catalogue import MODELS
from musclepipe.model.parameters import THESIS
from musclepipe.numerics.quantities import ending_point, saturation_point
from musclepipe.pipeline import complete_ids, read_metadata, write_parquet

POINTS = Path("processed") / "points.parquet"
_NEEDED = ["time_s", "se_force_N", "ce_length_mm"]


def _changed(parameters: dict) -> dict:
    return {p.name: parameters[p.name] for p in THESIS if parameters.get(p.name, p.value) != p.value}


def analyze(data: str | Path) -> pd.DataFrame:
    """One row per complete run: its config and its saturation (N) and ending (mm) points."""
    data = Path(data)
    files = complete_ids(data)
    if not files:
        raise InputError(f"no complete runs under {str(data / 'runs')!r}; run `musclepipe sweep` first")
    rows = []
    for run_id, path in sorted(files.items()):
        meta = read_metadata(path)
        row = {k: meta.get(k) for k in ("model", "frequency_hz", "load_N", "duration_s", "end", "stimulation",
                                       "reflex_phase", "substeps")}
        changed = _changed(meta.get("parameters", {}))
        output = meta.get("run", {}).get("output", {}) or {}
        row.update(run_id=run_id, changed_parameters=json.dumps(changed, sort_keys=True),
                   thesis_parameters=not changed, every=int(output.get("every", 1) or 1))
        names = set(pq.read_schema(path).names)
        if set(_NEEDED) <= names:
            df = pq.read_table(path, columns=_NEEDED).to_pandas()
            df.attrs["musclepipe"] = meta
            row.update(saturation_point_N=saturation_point(df), ending_point_mm=ending_point(df))
        else:  # the config kept other columns only
            row.update(saturation_point_N=float("nan"), ending_point_mm=float("nan"))
        rows.append(row)
    points = pd.DataFrame(rows)
    out = data / POINTS
    out.parent.mkdir(parents=True, exist_ok=True)
    write_parquet(pa.Table.from_pandas(points, preserve_index=False), out)
    return points


def _thesis_run(points: pd.DataFrame, model: int, frequency: int) -> pd.Series | None:
    m = MODELS[model]
    sel = points[(points.model == model) & (points.frequency_hz == frequency) & points.thesis_parameters
                 & (points.end == m.end.name.lower()) & (points.stimulation == "tetanus")
                 & (points.duration_s == m.duration_s) & (points.every == 1)]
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
