"""A rig's own export as TRIALS: other column names, units in the headers, any separator, no
release-time or frequency column.

- **Files**: ``.csv``, ``.tsv``, ``.txt`` (the separator detected: comma, semicolon, tab or
  whitespace; a decimal comma with semicolons), ``.parquet``, ``.mat`` (MATLAB v5/v7: one
  vector per variable, all of one length; v7.3 files are HDF5 and not read).
- **Names**: a column is ours when its name without the unit, lower-cased with spaces as
  underscores, is ours, ours without its unit suffix, or an alias (:data:`ALIASES`:
  ``Time (ms)`` is ``time_s``, ``Length [um]`` is ``total_length_mm``, ``Sweep`` is ``trial``);
  ``--map OURS=THEIRS`` names any other.
- **Units**: a unit in brackets or parentheses at the end of a header (``Force (mN)``,
  ``Length [um]``, ``Time (ms)``) is read with pint and the column converted to ours (s, mm, N,
  Hz); no unit means ours.
- **Release time** (absent): found in each trial's length trace (:func:`detect_release`).
- **Frequency** (absent): ``frequency`` (the ``--frequency`` option) for every trial.

Every error is one line naming the file, and the column and row where there is one.
"""

from __future__ import annotations

import csv
import functools
import io
import re
from pathlib import Path

import numpy as np
import pandas as pd

from musclepipe.errors import InputError

#: The columns of a TRIALS file (one row per sample; the per-trial ones constant within a trial),
#: which a rig's file is mapped onto (:mod:`.trials` reads them)
COLUMNS = ("trial", "frequency_hz", "load_N", "release_time_s", "time_s", "total_length_mm", "force_N")

UNITS = {"trial": None, "frequency_hz": "Hz", "load_N": "N", "release_time_s": "s", "time_s": "s",
         "total_length_mm": "mm", "force_N": "N"}
SUFFIX = re.compile(r"_(hz|n|s|mm)$", re.I)
#: other names a column is taken for without --map (compared as the names are: lower case,
#: spaces as underscores, the unit left out)
ALIASES = {"total_length_mm": ("length",), "force_N": ("tension",), "release_time_s": ("release",),
           "trial": ("sweep",)}
UNIT_IN_HEADER = re.compile(r"^(.*?)\s*[\(\[]\s*([^\)\]]*?)\s*[\)\]]\s*$")
TEXT = (".csv", ".tsv", ".txt")
SEPARATORS = (";", "\t", ",", r"\s+")


def parse_map(items: list[str] | None) -> dict[str, str]:
    """``OURS=THEIRS`` pairs as {ours: theirs}; one-line InputError otherwise."""
    out = {}
    for item in items or ():
        ours, sep, theirs = item.partition("=")
        ours, theirs = ours.strip(), theirs.strip()
        if not sep or not theirs:
            raise InputError(f"--map {item!r}: expected OURS=THEIRS (e.g. force_N='Force (mN)')")
        if ours not in COLUMNS:
            raise InputError(f"--map {item!r}: {ours!r} is not one of {', '.join(COLUMNS)}")
        out[ours] = theirs
    return out


def split_header(header: str) -> tuple[str, str | None]:
    """("Force", "mN") from "Force (mN)"; (header, None) when it names no unit."""
    m = UNIT_IN_HEADER.match(str(header))
    return (m.group(1).strip(), m.group(2).strip() or None) if m else (str(header).strip(), None)


def _key(name: str) -> str:
    return re.sub(r"\s+", "_", name.strip().lower())


def _sniff(path: Path, text: str) -> dict:
    """read_csv options for a text file: the separator that splits its first lines into the same
    number (> 1) of fields most often; a decimal comma when the separator is a semicolon or a tab
    and the fields hold digits with commas."""
    lines = [ln for ln in text.splitlines()[:50] if ln.strip()]
    if not lines:
        raise InputError(f"trials file {str(path)!r} is empty")
    best, score = None, 0
    for sep in SEPARATORS:
        if sep == r"\s+":
            counts = [len(ln.split()) for ln in lines]
        else:
            counts = [len(next(csv.reader([ln], delimiter=sep))) for ln in lines]
        n = max(set(counts), key=counts.count)
        s = counts.count(n) if n > 1 else 0
        if s > score:
            best, score = sep, s
    if best is None:
        raise InputError(f"trials file {str(path)!r}: no separator (comma, semicolon, tab, whitespace) splits its lines")
    opts = {"sep": best} if best != r"\s+" else {"sep": r"\s+", "engine": "python"}
    if best in (";", "\t") and any(re.search(r"\d,\d", ln) for ln in lines[1:]):
        opts["decimal"] = ","
    return opts


def _read_mat(path: Path) -> pd.DataFrame:
    from scipy import io as sio

    try:
        data = sio.loadmat(path, squeeze_me=True)
    except NotImplementedError:
        raise InputError(f"trials file {str(path)!r}: MATLAB v7.3 (HDF5) files are not read; save with -v7") from None
    cols = {k: np.atleast_1d(v) for k, v in data.items() if not k.startswith("__")}
    cols = {k: (v if v.dtype.kind in "fiub" else np.array([str(x) for x in v])) for k, v in cols.items()
            if v.ndim == 1}
    sizes = {v.size for v in cols.values()}
    if len(sizes) != 1:
        raise InputError(f"trials file {str(path)!r}: its vectors have different lengths "
                         f"({', '.join(f'{k} {v.size}' for k, v in cols.items())})")
    return pd.DataFrame(cols)


def read_table(path: str | Path) -> pd.DataFrame:
    """The file as read, headers untouched (module doc for the formats)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"trials file {str(path)!r} does not exist")
    suffix = p.suffix.lower()
    try:
        if suffix == ".parquet":
            return pd.read_parquet(p)
        if suffix == ".mat":
            return _read_mat(p)
        if suffix in TEXT:
            text = p.read_text(errors="replace")
            return pd.read_csv(io.StringIO(text), **_sniff(p, text))
    except InputError:
        raise
    except Exception as e:  # a parser's own error, as one line
        raise InputError(f"trials file {str(path)!r} could not be read: "
                         f"{str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
    raise InputError(f"trials file {str(path)!r}: expected a .csv, .tsv, .txt, .parquet or .mat file")


@functools.cache
def _units():
    import pint  # lazily: only a header with a unit pays for the registry

    return pint.UnitRegistry()


def _factor(path: Path, column: str, unit: str, ours: str) -> float:
    try:
        return float(_units().Quantity(1.0, unit.replace("µ", "u").replace("μ", "u")).to(ours).magnitude)
    except Exception as e:
        raise InputError(f"{path}: column {column!r}: unit {unit!r} is not a unit of {ours} "
                         f"({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None


def standardise(df: pd.DataFrame, path: str | Path, mapping: dict[str, str] | None = None) -> pd.DataFrame:
    """Our columns, in our units, from a rig's table: names matched or mapped, units converted.
    Columns the file lacks are left out (release_time_s, frequency_hz may be supplied after)."""
    path = Path(path)
    mapping = dict(mapping or {})
    headers = [str(c) for c in df.columns]
    parsed = {h: split_header(h) for h in headers}
    found: dict[str, str] = {}
    for ours, theirs in mapping.items():
        hit = [h for h in headers if h == theirs] or [h for h in headers if _key(h) == _key(theirs)
                                                     or _key(parsed[h][0]) == _key(theirs)]
        if not hit:
            raise InputError(f"{path}: --map {ours}={theirs}: no column {theirs!r} (columns: {', '.join(headers)})")
        found[ours] = hit[0]
    for ours in COLUMNS:
        if ours in found:
            continue
        names = {ours.lower(), SUFFIX.sub("", ours.lower()), *ALIASES.get(ours, ())}
        hit = [h for h in headers if h not in found.values() and (_key(h) in names or _key(parsed[h][0]) in names)]
        if len(hit) > 1:
            raise InputError(f"{path}: columns {', '.join(map(repr, hit))} could all be {ours}; name one with "
                             f"--map {ours}=THEIRS")
        if hit:
            found[ours] = hit[0]
    out = {}
    for ours, h in found.items():
        col = df[h]
        unit = parsed[h][1]
        if ours == "trial":
            out[ours] = col
            continue
        v = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
        bad = ~np.isfinite(v)
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(f"{path}: column {h!r}, row {i + 1}: {col.iloc[i]!r} is not a number (NaN, empty, "
                             "text or infinite)")
        out[ours] = v * (_factor(path, h, unit, UNITS[ours]) if unit else 1.0)
    return pd.DataFrame(out)


def detect_release(time_s: np.ndarray, length_mm: np.ndarray, window_s: float = 0.008,
                   step_s: float = 5e-5) -> float:
    """The release time of one trial, from its length trace: the clamp holds the length (noise
    only) until the release, then the bodies start from rest, so the length departs as
    L0 + c2 (t - tr)^2 + c3 (t - tr)^3.  The first sample that leaves the held level (the first
    half's median) by 8 noise sd (the sd of the first half's sample-to-sample differences /
    sqrt 2) and stays out for 5 samples gives a rough time; tr is the grid point (``step_s``)
    within 10 ms before it whose least-squares fit of that onset, over the same samples (20 ms
    before the rough time to ``window_s`` after it) for every candidate, leaves the least
    residual.  Raises InputError when the length never leaves its held level."""
    t = np.asarray(time_s, float)
    L = np.asarray(length_mm, float)
    if t.size < 40:
        raise InputError(f"{t.size} samples: too few to find the release in (give release_time_s)")
    half = t.size // 2
    sd = float(np.std(np.diff(L[:half])) / np.sqrt(2))
    level = float(np.median(L[:half]))
    thr = max(8 * sd, 1e-9 * max(1.0, abs(level)))
    out = np.abs(L - level) > thr
    run = np.convolve(out.astype(int), np.ones(5, int), "valid") == 5
    if not run.any():
        raise InputError("the length never leaves its held level: no release found")
    rough = float(t[int(np.argmax(run))])
    w = (t >= rough - 0.02) & (t <= rough + window_s)
    tw, Lw = t[w], L[w]
    best, best_ssr = rough, np.inf
    for tr in np.arange(rough - 0.01, rough + step_s / 2, step_s):
        u = np.maximum(tw - tr, 0.0)
        A = np.column_stack([np.ones(u.size), u ** 2, u ** 3])
        coef, *_ = np.linalg.lstsq(A, Lw, rcond=None)
        ssr = float(np.sum((Lw - A @ coef) ** 2))
        if ssr < best_ssr:
            best, best_ssr = float(tr), ssr
    return best


def rig_frame(path: str | Path, mapping: dict[str, str] | None = None, frequency: int | None = None
              ) -> tuple[pd.DataFrame, dict[str, float]]:
    """A TRIALS table (:data:`~musclepipe.studies.identify.trials.COLUMNS`) from a rig's file,
    and the release times detected where the file has none ({trial: s}, else {})."""
    path = Path(path)
    df = standardise(read_table(path), path, mapping)
    if "frequency_hz" not in df:
        if frequency is None:
            raise InputError(f"{path}: no frequency column (frequency_hz); give --frequency or --map frequency_hz=THEIRS")
        df["frequency_hz"] = float(frequency)
    needed = [c for c in ("trial", "time_s", "total_length_mm", "force_N", "load_N") if c not in df]
    if needed:
        raise InputError(f"{path}: missing column(s) {', '.join(needed)} (columns: "
                         f"{', '.join(map(str, read_table(path).columns))}); name them with --map OURS=THEIRS")
    if df["trial"].isna().any():
        i = int(np.argmax(df["trial"].isna().to_numpy()))
        raise InputError(f"{path}: column trial, row {i + 1}: empty")
    found = {}
    if "release_time_s" not in df:
        rel = np.empty(len(df))
        for name, idx in df.groupby("trial", sort=False).indices.items():
            try:
                found[str(name)] = detect_release(df["time_s"].to_numpy()[idx], df["total_length_mm"].to_numpy()[idx])
            except InputError as e:
                raise InputError(f"{path}: trial {name!r}: {e}") from None
            rel[idx] = found[str(name)]
        df["release_time_s"] = rel
    return df[list(COLUMNS)], found
