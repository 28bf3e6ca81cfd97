"""One summary row per run: its config and the quantities a researcher reads off it.

:func:`summarize` turns a frame of :func:`musclepipe.simulate` / ``simulate_batch`` (or one read
back from a sweep) into a dict of plain values whose keys and types are declared once, in
:data:`COLUMNS`, with their units; :func:`to_table` makes a typed :class:`pyarrow.Table` of many
rows, ready for one Parquet file per chunk or sweep.  The pipeline fills ``run_id``.

Definitions (docs/spec.md sections in brackets; "a column is absent" gives NaN, or None for integers):

* config: ``model``, ``frequency_hz``, ``load_N``, ``duration_s``, ``protocol``
  (:attr:`Protocol.name`), ``substeps``, and one column per parameter whose value differs from
  the thesis's, named as the parameter, in its SI unit (:data:`musclepipe.model.parameters.THESIS`).
* ``saturation_point_N``, ``ending_point_mm`` (§5.1, docs/spec.md §9): exactly
  :func:`~musclepipe.numerics.quantities.saturation_point` and ``ending_point``;
  ``points_reason``: why they are NaN (None when measured).
* ``peak_se_force_N``: the largest SE force of the run; ``buildup_time_s``: the first time at
  which the mid-ripple SE force over the trailing stimulation period 1/f reaches 90 % of the
  saturation point (NaN for a single twitch, or when the saturation point is NaN, not positive
  or never reached).  Mid-ripple, not the force itself: the first 20 Hz twitch alone reaches
  90 %.  The isometric Model 1 builds up as a first-order lag, tau = b / (k_SE/2 + k_PE) =
  0.052 s: 90 % at tau ln 10 = 0.12 s at every frequency (within 6 %, tested), and the 98 % that
  ``claims`` reads at tau ln 50 = 0.20 s, the "about 0.2 s at every frequency" of §5.1.
* ``final_total_length_mm``, ``final_ce_length_mm``: the last sample's lengths.
* ``peak_ce_shortening_velocity_cm_s``: the largest CE velocity (positive = shortening, docs/spec.md §1).
* ``stimulus_count``: stimuli delivered up to the last sample (1 + floor(f T) for a tetanus).
* ``energy_residual``: |W_ce + W_load - dE - D| / (|W_ce| + |W_load| + D) at the last sample,
  i.e. the energy error relative to the energy the run moved (dimensionless).  The kernel
  integrates the work and dissipation terms inside its RK4 steps, so this is the scheme's
  error, ~1e-6 with thesis parameters.  The error accumulates, so the last sample stands for
  the run (``tests/test_summary.py`` checks that no sample's residual is much larger) at none of
  the cost of reading four whole columns.
* ``ia_mean_hz``, ``ia_max_hz`` (§4.3.2.7, docs/spec.md §7): time mean and maximum of the Ia rate, for
  the models with a reflex (7, 8); NaN for the others.
* Quick release (§4.3.9, §5.9, docs/spec.md §8; runs whose end is ``held_then_free``, NaN otherwise),
  the quantities :mod:`musclepipe.analysis.quickrelease` reads: ``release_force_ratio`` = ef /
  Fmax (the thesis's F/Fmax axis, Fmax = the hold's saturation point); ``release_velocity_cm_s``
  = the thesis's derivative method (``quickrelease.derivative_velocity``: the largest shortening
  speed of the total length after the release); ``release_ce_length_mm`` = the CE length at the
  last sample before the release and ``release_ce_shortening_50ms_mm`` = how much the CE
  shortens in the 50 ms after it (``quickrelease.diagnosis``; negative when it lengthens, a
  load above Fmax).  The fitted slopes of the upper and middle points need the whole record and
  stay in the quick-release analysis.

Cost: numpy reductions over the column arrays (a frame's read from a view without its attrs, which
pandas copies into every Series); :func:`summarize_runs` takes the arrays of one kernel call's runs
(:mod:`musclepipe.numerics.batch_summary`), each quantity across the runs at once, without pandas.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterator, Mapping, Sequence

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from musclepipe.errors import InputError
from musclepipe.model.catalogue import MODELS
from musclepipe.model.parameters import BY_NAME, THESIS
from musclepipe.numerics.quantities import hold_end, mid_ripple_of, require_columns, steady_window, trailing_extremes

if TYPE_CHECKING:  # a frame's summary has the frame; summaries from the kernel's arrays need no pandas
    import pandas as pd


@dataclass(frozen=True)
class Column:
    """One summary column: name, Arrow type alias (``pyarrow.type_for_alias``), unit, meaning."""

    name: str
    type: str
    unit: str
    description: str


_C = Column
#: The run's config, in row order; the changed parameters follow (:func:`parameter_column`).
CONFIG_COLUMNS: tuple[Column, ...] = (
    _C("run_id", "string", "", "content address of the run (filled by the pipeline)"),
    _C("model", "int8", "", "thesis model 1-9 (docs/spec.md §5)"),
    _C("frequency_hz", "int16", "Hz", "base stimulation frequency"),
    _C("load_N", "float64", "N", "external force ef on Body3"),
    _C("duration_s", "float64", "s", "simulated time"),
    _C("protocol", "string", "", "end condition [+single-twitch] [+integrated-phase]"),
    _C("substeps", "int32", "", "RK4 steps per sample interval"),
)
#: What the run shows, in row order.
RESULT_COLUMNS: tuple[Column, ...] = (
    _C("saturation_point_N", "float64", "N", "mid-ripple SE force of the steady state (§5.1)"),
    _C("ending_point_mm", "float64", "mm", "mid-ripple CE length of the steady state (§5.1)"),
    _C("points_reason", "string", "", "why the saturation and ending points are NaN; null when measured"),
    _C("peak_se_force_N", "float64", "N", "largest SE force"),
    _C("buildup_time_s", "float64", "s",
       "first time the mid-ripple SE force (one period) reaches 90 % of the saturation point"),
    _C("final_total_length_mm", "float64", "mm", "total length at the last sample"),
    _C("final_ce_length_mm", "float64", "mm", "CE length at the last sample"),
    _C("peak_ce_shortening_velocity_cm_s", "float64", "cm/s", "largest CE velocity, positive = shortening"),
    _C("stimulus_count", "int32", "", "stimuli up to the last sample"),
    _C("energy_residual", "float64", "1", "|W_ce + W_load - dE - D| / (|W_ce| + |W_load| + D), last sample"),
    _C("ia_mean_hz", "float64", "Hz", "time mean of the Ia rate (Models 7-8; NaN otherwise)"),
    _C("ia_max_hz", "float64", "Hz", "largest Ia rate (Models 7-8; NaN otherwise)"),
    _C("release_force_ratio", "float64", "1", "ef / Fmax of a quick release (§5.9)"),
    _C("release_velocity_cm_s", "float64", "cm/s",
       "derivative method: largest shortening speed of the total length after the release"),
    _C("release_ce_length_mm", "float64", "mm", "CE length at the last sample before the release"),
    _C("release_ce_shortening_50ms_mm", "float64", "mm", "CE shortening in the 50 ms after the release"),
)
COLUMNS: tuple[Column, ...] = CONFIG_COLUMNS + RESULT_COLUMNS
BY_COLUMN = {c.name: c for c in COLUMNS}
assert not set(BY_COLUMN) & set(BY_NAME), "a parameter column would shadow a summary column"

BUILDUP_FRACTION = 0.9
BUILDUP_DIRECT = 8192  # samples read by the build-up search's first windows (8192 // n windows of n)
BUILDUP_SEGMENT = 1024  # fewest window ends in its later segments (then doubling)
RELEASE_SPAN_S = 0.05  # quickrelease.diagnosis's "first 50 ms"
_TOL = 1e-12
_NAN = math.nan


def parameter_column(name: str) -> Column:
    """The column of a parameter that differs from the thesis: its name, float64, its SI unit."""
    p = BY_NAME.get(name)
    if p is None:
        raise InputError(f"{name!r} is not a parameter (`musclepipe params` lists them)")
    return Column(p.name, "float64", p.unit, f"parameter (thesis: {p.value:g} {p.unit}): {p.description}")


def _changed(parameters: Mapping) -> dict[str, float]:
    return {p.name: float(parameters[p.name]) for p in THESIS
            if p.name in parameters and parameters[p.name] != p.value}


def _config(meta: Mapping) -> dict:
    def get(key, cast):
        v = meta.get(key)
        return None if v is None else cast(v)

    row = {"run_id": None, "model": get("model", int), "frequency_hz": get("frequency_hz", int),
           "load_N": get("load_N", float), "duration_s": get("duration_s", float),
           "protocol": get("protocol", str), "substeps": get("substeps", int)}
    row.update(_changed(meta.get("parameters") or {}))
    return row


class _FrameColumns(Mapping):
    """A frame's columns as numpy arrays, read when asked for."""

    def __init__(self, frame: pd.DataFrame):
        self._frame = frame
        self._names = frame.columns
        self._view: pd.DataFrame | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        if self._view is None:
            import pandas as pd  # here: the summaries of kernel arrays never load it
            self._view = pd.DataFrame(self._frame, copy=False)  # without attrs: no deep copy per column
        return self._view[name].to_numpy()

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: object) -> bool:
        return name in self._names


def summarize(frame: pd.DataFrame) -> dict:
    """The summary row of one run (keys: :data:`CONFIG_COLUMNS`, the changed parameters, then
    :data:`RESULT_COLUMNS`), from its frame and ``frame.attrs["musclepipe"]``.

    Works on any subset of the columns: a quantity whose column is absent is NaN (None for the
    stimulus count).  A frame without ``time_s`` raises :class:`InputError`."""
    require_columns(frame, ("time_s",), "summarize")
    return summarize_columns(_FrameColumns(frame), frame.attrs.get("musclepipe", {}))


#: the sample columns :func:`summarize_runs` reads (any of them may be absent)
READ = ("total_length_mm", "ce_length_mm", "ce_velocity_cm_s", "se_force_N", "work_ce_J", "work_load_J",
        "dissipated_J", "stored_energy_change_J", "stimulus_count", "ia_rate_hz")
ENERGY = ("work_ce_J", "work_load_J", "stored_energy_change_J", "dissipated_J")  # the residual's terms, in its order
_RELEASE = ("release_force_ratio", "release_velocity_cm_s", "release_ce_length_mm", "release_ce_shortening_50ms_mm")
_RESULT_KEYS = tuple(c.name for c in RESULT_COLUMNS if c.name not in _RELEASE)  # in row order, then _RELEASE


def _nans(n: int) -> np.ndarray:
    return np.full(n, _NAN)


def _last(x: np.ndarray | None, n: int) -> np.ndarray:
    return x[:, -1] if x is not None and x.shape[1] else _nans(n)


def _peak(x: np.ndarray | None, n: int) -> np.ndarray:
    return np.max(x, axis=1) if x is not None and x.shape[1] else _nans(n)


def _groups(keys) -> dict:
    """key -> indices of the runs with that key, in order."""
    out: dict = {}
    for i, k in enumerate(keys):
        out.setdefault(k, []).append(i)
    return out


def _rows(x: np.ndarray, idx: list[int]) -> np.ndarray:
    """x[idx] without a copy when idx is every row in order."""
    return x if len(idx) == len(x) else x[idx]


def _buildup(t: np.ndarray, force: np.ndarray | None, sat: np.ndarray, metas: Sequence[Mapping]) -> np.ndarray:
    """Per run, the first sample time at which the mid-ripple SE force over the trailing
    stimulation period (1/f, as ``claims._buildup_times`` reads it) reaches BUILDUP_FRACTION of
    its ``sat``.  Read in growing segments, so a run that builds up early costs a segment, not
    the whole run; the runs with the same samples per period are searched together."""
    out = _nans(len(metas))
    if force is None or len(t) < 2:
        return out
    step = (float(t[-1]) - float(t[0])) / (len(t) - 1)
    by_period: dict[int, list[int]] = {}  # samples per period -> the runs searched together
    for i, m in enumerate(metas):
        f = m.get("frequency_hz")
        if sat[i] > 0.0 and f and m.get("stimulation") != "single_twitch":
            by_period.setdefault(max(1, int(round(1.0 / float(f) / step))), []).append(i)
    for n, idx in by_period.items():
        left = np.asarray(idx)
        threshold = BUILDUP_FRACTION * sat[left]
        # a: the first window end of a segment; the first segment's windows, a few periods'
        # worth of samples in all (most runs build up within them), are read one by one, the
        # later segments' by trailing_extremes
        a, size = n - 1, max(1, BUILDUP_DIRECT // n)
        while a < force.shape[1] and len(left):
            seg = force[left, a - n + 1:a + size]
            if a == n - 1:
                windows = sliding_window_view(seg, n, axis=1)
                hi, lo = np.max(windows, axis=2), np.min(windows, axis=2)
            else:
                hi, lo = trailing_extremes(seg, n)
            reached = 0.5 * (hi + lo) >= threshold[:, None]
            k = np.argmax(reached, axis=1)
            hit = reached[np.arange(len(left)), k]
            out[left[hit]] = t[a + k[hit]]
            left, threshold = left[~hit], threshold[~hit]
            a, size = a + size, max(2 * size, BUILDUP_SEGMENT)
    return out


def _energy_residual(cols: Mapping[str, np.ndarray], n: int) -> np.ndarray:
    if not all(c in cols for c in ENERGY) or not cols["work_ce_J"].shape[1]:
        return _nans(n)
    w_ce, w_load, stored, dissipated = (cols[c][:, -1] for c in ENERGY)
    scale = np.abs(w_ce) + np.abs(w_load) + np.abs(dissipated)
    return np.divide(np.abs(w_ce + w_load - stored - dissipated), scale, out=_nans(n), where=scale > 0.0)


def _ia(cols: Mapping[str, np.ndarray], metas: Sequence[Mapping]) -> tuple[np.ndarray, np.ndarray]:
    mean, peak = _nans(len(metas)), _nans(len(metas))
    ia = cols.get("ia_rate_hz")
    if ia is None or not ia.shape[1]:
        return mean, peak
    idx = [i for i, m in enumerate(metas) if (model := MODELS.get(m.get("model"))) is not None and model.reflex]
    if idx:
        x = _rows(ia, idx)
        mean[idx], peak[idx] = np.mean(x, axis=1), np.max(x, axis=1)
    return mean, peak


def _release(t: np.ndarray, cols: Mapping[str, np.ndarray], meta: Mapping, sat: float) -> dict:
    """The quick-release quantities of one run (``cols``: its 1-D columns)."""
    out = dict.fromkeys(_RELEASE, _NAN)
    if hold_end(meta) is None:
        return out
    p = meta.get("parameters") or {}
    release = p.get("release_time", BY_NAME["release_time"].value)
    k = int(np.searchsorted(t, release - _TOL, side="left"))  # first sample at or after the release
    if not 1 <= k < len(t) - 1:
        return out  # the run ends before (or at) the release
    load = meta.get("load_N")
    if load is not None and sat == sat and sat != 0.0:
        out["release_force_ratio"] = float(load) / sat
    if "ce_length_mm" in cols:
        ce = cols["ce_length_mm"]
        out["release_ce_length_mm"] = float(ce[k - 1])
        k50 = int(np.searchsorted(t, t[k] + RELEASE_SPAN_S - _TOL, side="left"))
        if k50 < len(t):
            out["release_ce_shortening_50ms_mm"] = float(ce[k - 1] - ce[k50])
    if "total_length_mm" in cols:
        x, tt = cols["total_length_mm"][k - 1:], t[k - 1:]
        # np.gradient's central differences at samples k .. n-2 and its one-sided one at n-1
        central = (x[2:] - x[:-2]) / (tt[2:] - tt[:-2])
        edge = (x[-1] - x[-2]) / (tt[-1] - tt[-2])
        out["release_velocity_cm_s"] = -min(float(np.min(central)), float(edge)) / 10.0  # mm/s -> cm/s
    return out


def summarize_columns(cols: Mapping[str, np.ndarray], meta: Mapping) -> dict:
    """:func:`summarize` on column arrays (``time_s`` and any of the frame's columns, in the
    frame's units) and the run's metadata (the frame's ``attrs["musclepipe"]``)."""
    if "time_s" not in cols:
        raise InputError(f"summarize needs column 'time_s' (its columns: {', '.join(cols) or 'none'})")
    arrays = {c: np.asarray(cols[c])[None] for c in READ if c in cols}
    return summarize_runs(np.asarray(cols["time_s"]), arrays, [meta])[0]


def summarize_runs(t: np.ndarray, cols: Mapping[str, np.ndarray], metas: Sequence[Mapping]) -> list[dict]:
    """:func:`summarize_columns` of many runs sampled at the same times ``t``, computed across
    the runs at once: ``cols`` maps a column name (of :data:`READ`) to a 2-D array, a row per
    run in the order of ``metas`` (each row ``len(t)`` samples, or the last sample alone for a
    column read at the last sample only: the stimulus count, the energy terms, the total length
    without a quick release).  The same rows, bit for bit, as one call per run."""
    n = len(metas)
    force, ce = cols.get("se_force_N"), cols.get("ce_length_mm")
    sat, end = _nans(n), _nans(n)
    reasons: list[str | None] = [None] * n
    for hold, idx in _groups(hold_end(m) for m in metas).items():
        window = steady_window(t, hold)
        if isinstance(window, str):
            for i in idx:
                reasons[i] = window
            continue
        for x, dest in ((force, sat), (ce, end)):
            if x is not None:
                w = _rows(x, idx)[:, window]
                dest[idx] = mid_ripple_of(w, axis=1)
    count = cols.get("stimulus_count")
    counts = [None] * n if count is None or not count.shape[1] else [int(c) for c in count[:, -1].tolist()]
    ia_mean, ia_max = _ia(cols, metas)
    results = zip(sat.tolist(), end.tolist(), reasons, _peak(force, n).tolist(), _buildup(t, force, sat, metas).tolist(),
                  _last(cols.get("total_length_mm"), n).tolist(), _last(ce, n).tolist(),
                  _peak(cols.get("ce_velocity_cm_s"), n).tolist(), counts, _energy_residual(cols, n).tolist(),
                  ia_mean.tolist(), ia_max.tolist())
    rows = []
    for i, (meta, values) in enumerate(zip(metas, results)):
        row = _config(meta)
        row.update(zip(_RESULT_KEYS, values))
        if hold_end(meta) is None:
            row.update(dict.fromkeys(_RELEASE, _NAN))
        else:
            row.update(_release(t, {c: x[i] for c, x in cols.items()}, meta, row["saturation_point_N"]))
        rows.append(row)
    return rows


def schema(parameters: Sequence[str] = ()):
    """The :class:`pyarrow.Schema` of summary rows with these changed-parameter columns; each
    field's metadata holds its unit and description."""
    import pyarrow as pa

    cols = CONFIG_COLUMNS + tuple(parameter_column(p) for p in parameters) + RESULT_COLUMNS
    return pa.schema([pa.field(c.name, pa.type_for_alias(c.type),
                               metadata={"unit": c.unit, "description": c.description}) for c in cols])


def to_table(rows: Sequence[Mapping], parameters: Sequence[str] | None = None):
    """Summary rows as one :class:`pyarrow.Table` (:func:`schema`).  ``parameters``: the
    parameter columns (default: every parameter some row changes, in the thesis's order); a row
    that does not change one gets the thesis's value, so every run of a sweep has every column."""
    import pyarrow as pa
    from musclepipe.numerics.arrow_arrays import array  # pa.array would import pandas

    present = {k for r in rows for k in r if k in BY_NAME}
    if parameters is None:
        parameters = [p.name for p in THESIS if p.name in present]
    elif present - set(parameters):
        raise InputError(f"rows change parameter(s) {', '.join(sorted(present - set(parameters)))} "
                         "that are not among the table's parameter columns")
    sch = schema(parameters)
    arrays = []
    for field in sch:
        p = BY_NAME.get(field.name)  # a parameter: the thesis's value where a row does not change it
        arrays.append(array(np.full(len(rows), p.value) if p is not None and field.name not in present
                            else [r.get(field.name, None if p is None else p.value) for r in rows], field.type))
    return pa.Table.from_arrays(arrays, schema=sch)
