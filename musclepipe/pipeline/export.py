"""One run's samples as a file for another tool: Parquet, CSV, or a MATLAB .mat.

The thesis's models are Simulink models, and its readers work in MATLAB: ``musclepipe run --out
x.mat`` and ``musclepipe export --data DIR --run RUN_ID --out x.mat`` give them a run to load with
``load('x.mat')``.

* ``.parquet``: :func:`musclepipe.pipeline.io.write_parquet` (the metadata in the schema).
* ``.mat`` (``scipy.io.savemat``, MATLAB 5 format, compressed): one column vector per signal,
  named as the frame's columns (``time_s``, ``se_force_N``, ...: valid MATLAB names; a text
  column with one value, a sweep's ``run_id``, is that one string), and
  ``metadata``, a struct of the run's metadata (model, protocol, ``parameters`` as a nested
  struct, ...; a missing value (None) is an empty matrix).
* ``.csv``: one header row of column names, then one row per sample; the metadata as JSON on a
  first line starting ``#`` (``pandas.read_csv(f, comment="#")``,
  MATLAB ``readtable(f, "CommentStyle", "#")``).  Numbers are written with 17 significant digits
  (``%.17g``), so they read back to the same float64.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from musclepipe.errors import InputError

#: file suffix -> what it is (the formats :func:`write_frame` writes)
FORMATS = {".parquet": "Parquet", ".csv": "CSV", ".mat": "MATLAB .mat"}


def check_format(option: str, path: Path) -> str:
    """The suffix of ``path`` if it is one of :data:`FORMATS`, else one InputError line."""
    if path.suffix not in FORMATS:
        raise InputError(f"{option} {str(path)!r} must end in {', '.join(FORMATS)} (Parquet, CSV or MATLAB)")
    return path.suffix


def _mat_value(v):
    """A metadata value as savemat takes it: dicts as structs, None as an empty matrix, lists of
    numbers as vectors and other lists as cell arrays."""
    import numpy as np

    if v is None:
        return np.zeros((0, 0))
    if isinstance(v, dict):
        return {str(k): _mat_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        if v and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            return np.asarray(v, dtype=float)
        cell = np.empty((len(v),), dtype=object)
        for i, x in enumerate(v):
            cell[i] = _mat_value(x)
        return cell
    return v


#: 17 significant digits: every float64 reads back the same
CSV_FLOAT_FORMAT = "%.17g"


def csv_comment(meta: dict) -> str:
    """A CSV file's first line: the run's metadata as JSON after ``# musclepipe ``."""
    return "# musclepipe " + json.dumps(meta, default=str, allow_nan=True) + "\n"


def write_frame(df, path: str | Path, metadata: dict | None = None) -> None:
    """Write the frame ``df`` (``simulate``'s, or a sweep's run) to ``path`` in the format its
    suffix names; ``metadata`` updates ``df.attrs["musclepipe"]``.  Not atomic: the caller
    writes to a temporary name and renames (``musclepipe.cli.run_output``)."""
    path = Path(path)
    meta = dict(df.attrs.get("musclepipe", {}))
    meta.update(metadata or {})
    suffix = check_format("output", path)
    if suffix == ".parquet":
        from musclepipe.pipeline.io import write_parquet

        write_parquet(df, path, meta, sidecar=False)  # a user's file: no dataset sidecar
    elif suffix == ".csv":
        with open(path, "w", encoding="utf-8", newline="") as f:
            f.write(csv_comment(meta))
            df.to_csv(f, index=False, float_format=CSV_FLOAT_FORMAT)
    else:
        import numpy as np
        import scipy.io

        arrays = {}
        for c in df.columns:
            col = df[c]
            if col.dtype == object or str(col.dtype) == "category":  # text (a sweep's run_id)
                values = col.astype(str).unique()
                arrays[str(c)] = str(values[0]) if len(values) == 1 else col.astype(str).to_numpy()
            else:
                arrays[str(c)] = np.ascontiguousarray(col.to_numpy())
        if "metadata" in arrays:
            raise InputError("a column named 'metadata' would hide the run's metadata in the .mat file")
        arrays["metadata"] = _mat_value(json.loads(json.dumps(meta, default=str)))
        scipy.io.savemat(path, arrays, do_compression=True, oned_as="column", appendmat=False)


def read_csv(path: str | Path):
    """A CSV written by :func:`write_frame` back as a DataFrame with its metadata in ``attrs``."""
    import pandas as pd

    path = Path(path)
    with open(path, encoding="utf-8") as f:
        first = f.readline()
    df = pd.read_csv(path, comment="#")
    if first.startswith("# musclepipe "):
        df.attrs["musclepipe"] = json.loads(first.removeprefix("# musclepipe "),
                                            parse_constant=lambda c: math.nan)
    return df
