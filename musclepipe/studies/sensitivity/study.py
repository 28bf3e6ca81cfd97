"""A sensitivity study end to end: sample -> evaluate -> analyse -> OUT/*.csv, OUT/indices.png.

The evaluation is either the simulator (:func:`simulate_design`: every point at every model,
frequency and load, run as one sweep of explicit points through
:mod:`musclepipe.pipeline.points_sweep`, so cached, resumable, on the local pool or on Dask,
summary rows only) or any function of the points (a test function with known indices,
Ishigami's); both give one table of outputs per case, and from there the path is one:
:func:`analyze_tables` -> :func:`write_study`.

Files under OUT:

* ``indices.csv``: ``[model, frequency_hz, load_N,] output, parameter, S1, S1_conf, ST, ST_conf``
  (Morris: ``mu_star, mu_star_conf, sigma, mu``), then ``blocks_used, blocks_dropped``, the
  first half's ``S1_half, ST_half`` (Morris ``mu_star_half``), ``converged`` and (Sobol)
  ``consistent``, ``sum_S1, sum_S1_conf`` (the output's sum of S1, the same in its rows); the
  case columns where the config gives a list;
* ``s2.csv``: second-order indices ``parameter_1, parameter_2, S2, S2_conf`` (Sobol with S2);
* ``points.csv``: every point of every case, its run id, parameter values and outputs (the
  table the indices come from: :func:`analyze_tables` on it gives them again);
* ``excluded.csv``: the points whose output is not finite (a diverged run, a quantity not
  measured) and why; their blocks are left out of the indices (:mod:`.design`);
* ``indices.png`` (``indices-model1.png``, ... where the study has several models): S1 and ST
  (Morris: mu* and sigma) with their intervals, a panel per output and case (:mod:`.plot`);
  ``study.json``: the config, counts, the checks and the sweep's outcome.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from musclepipe.errors import InputError
from musclepipe.studies.sensitivity.config import StudyConfig
from musclepipe.studies.sensitivity.design import Design, analyze, sample
from musclepipe.studies.sensitivity.limits import check_size
from musclepipe.studies.sensitivity.twitch import warnings_for as twitch_warnings

CASE = ("model", "frequency_hz", "load_N")


def design_of(cfg: StudyConfig) -> Design:
    return Design(names=tuple(cfg.names), bounds=tuple((lo, hi) for _, lo, hi in cfg.parameters),
                  method=cfg.method, samples=cfg.samples, second_order=cfg.second_order, levels=cfg.levels,
                  seed=cfg.seed)


def cases(cfg: StudyConfig) -> list[tuple[int, int, float]]:
    return [(m, f, load) for m in cfg.models for f in cfg.frequencies for load in cfg.loads]


@dataclass
class Evaluation:
    """Per case, a table with one row per design point: ``run_id`` (simulator), the outputs,
    ``reason`` (why a point has no value; empty when it has)."""

    tables: dict[tuple, pd.DataFrame]
    sweep: dict = field(default_factory=dict)  # the sweep's counts (simulator)


def evaluate_function(cfg: StudyConfig, x: np.ndarray, function) -> Evaluation:
    """``function(x)`` -> {output: values} or an array with a column per output, per case."""
    tables = {}
    for case in cases(cfg):
        y = function(x)
        cols = y if isinstance(y, dict) else {o: np.asarray(y).reshape(len(x), -1)[:, i] for i, o in enumerate(cfg.outputs)}
        t = pd.DataFrame({o: np.asarray(cols[o], dtype=float) for o in cfg.outputs})
        t["reason"] = np.where(t[list(cfg.outputs)].notna().all(axis=1), "", "not finite")
        tables[case] = t
    return Evaluation(tables)


def simulate_design(cfg: StudyConfig, x: np.ndarray, data, *, jobs=None, scheduler=None, dask_local=None,
                    dask_cluster=None, chunk_size=None, progress=None) -> Evaluation:
    """Every point at every case, as one summaries-only sweep into ``data``."""
    from musclepipe.pipeline.execute import run_sweep
    from musclepipe.pipeline.points_sweep import point_runs, points_config, unique_runs
    from musclepipe.pipeline.store import failure_path, read_failure
    from musclepipe.pipeline.summaries import read_summaries

    points = [{n: float(v) for n, v in zip(cfg.names, row)} for row in x]
    by_model = {m: point_runs(m, points, cfg.frequencies, cfg.loads, duration=cfg.duration,
                                  substeps=cfg.substeps) for m in cfg.models}
    runs = unique_runs([r for rs in by_model.values() for r in rs])
    sweep_cfg = points_config(f"sensitivity-{cfg.name}", path=None if cfg.path is None else str(Path(cfg.path).resolve()),
                              source_sha256=cfg.source_sha256, description=cfg.description)
    s = run_sweep(sweep_cfg, runs, data, jobs=jobs, scheduler=scheduler, dask_local=dask_local,
                  dask_cluster=dask_cluster, chunk_size=chunk_size, progress=progress)
    if s.interrupted:
        raise KeyboardInterrupt
    outputs = sorted(set(cfg.outputs) | {"saturation_point_N"})  # the saturation point explains NaNs
    table = read_summaries(Path(data), columns=["run_id", "points_reason", *outputs])
    rows = table.to_pandas().set_index("run_id") if table is not None else pd.DataFrame(columns=outputs)
    failed = {r.run_id: err for r, err in s.failed}
    tables = {}
    nf, nl = len(cfg.frequencies), len(cfg.loads)
    for m, rs in by_model.items():
        for fi, f in enumerate(cfg.frequencies):
            for li, load in enumerate(cfg.loads):
                ids = [rs[(p * nf + fi) * nl + li].run_id for p in range(len(points))]
                t = rows.reindex(ids)
                out = pd.DataFrame({"run_id": ids})
                for o in cfg.outputs_for(m):
                    out[o] = t[o].to_numpy(dtype=float)
                reason = []
                for rid, pr, sat, ok in zip(ids, t["points_reason"].tolist(), t["saturation_point_N"].tolist(),
                                            out[list(cfg.outputs_for(m))].notna().all(axis=1).tolist()):
                    if ok:
                        reason.append("")
                    elif sat <= 0:  # build-up time and release quantities are relative to it
                        reason.append("saturation point <= 0 (no net pull): no build-up time or release quantities")
                    elif rid in failed:
                        reason.append(str(failed[rid]))
                    elif rid not in rows.index:
                        path = failure_path(Path(data), rid)
                        reason.append(str(read_failure(path).get("error")) if path.exists() else "missing: no summary row")
                    else:
                        reason.append(str(pr) if isinstance(pr, str) and pr else "output not finite")
                out["reason"] = reason
                tables[(m, f, load)] = out
    counts = dict(runs=s.total, computed=s.computed, cached=s.cached, failed=len(s.failed), missing=s.missing,
                  errors=len(s.errors), wall_s=round(s.wall_s, 3), executor=s.executor, manifest=s.manifest)
    return Evaluation(tables, counts)


def half_design(design: Design) -> Design:
    """The design's first half: N/2 base samples (the first N/2 points of a Sobol' sequence of N
    are the sequence of N/2, so the first N/2 blocks are that design), or r/2 trajectories."""
    return replace(design, samples=design.samples // 2)


def _checks(design: Design, full: dict, half: dict) -> dict:
    """The half-design's estimates beside the full one's, ``converged`` (each index moved from
    N/2 to N by no more than its interval at N) and ``consistent`` (Sobol: S1 <= 1, and S1's
    interval not wholly above ST's: S1 is a part of ST)."""
    if design.method == "sobol":
        moved = [abs(full[k] - half[k]) <= full[f"{k}_conf"] for k in ("S1", "ST")]
        consistent = not (full["S1"] > 1 or full["S1"] - full["S1_conf"] > full["ST"] + full["ST_conf"])
        return {"S1_half": half["S1"], "ST_half": half["ST"], "converged": bool(all(moved)), "consistent": consistent}
    moved = abs(full["mu_star"] - half["mu_star"]) <= full["mu_star_conf"]
    return {"mu_star_half": half["mu_star"], "converged": bool(moved)}


def analyze_tables(cfg: StudyConfig, x: np.ndarray, evaluation: Evaluation):
    """-> (indices, s2, excluded) DataFrames, from each case's table of outputs; each index with
    its estimate from the design's first half and the checks of :func:`_checks`."""
    design = design_of(cfg)
    half = half_design(design)
    n_half = half.samples * design.block
    rows, s2rows, excluded = [], [], []
    for case, t in evaluation.tables.items():
        key = dict(zip(CASE, case))
        for o in cfg.outputs_for(case[0]):
            y = t[o].to_numpy(dtype=float)
            res = analyze(design, x, y)
            res_half = analyze(half, x[:n_half], y[:n_half])
            sums = {"sum_S1": res.sum_s1, "sum_S1_conf": res.sum_s1_conf} if design.method == "sobol" else {}
            for r, h in zip(res.rows, res_half.rows):
                rows.append({**key, "output": o, **r, "blocks_used": res.blocks_used,
                             "blocks_dropped": res.blocks_dropped, **_checks(design, r, h), **sums})
            s2rows += [{**key, "output": o, **r} for r in res.s2]
            bad = ~np.isfinite(t[o].to_numpy(dtype=float))
            for i in np.flatnonzero(bad):
                excluded.append({**key, "output": o, "point": int(i), "block": int(i // design.block),
                                 "run_id": t["run_id"].iat[i] if "run_id" in t else "",
                                 **{n: float(v) for n, v in zip(cfg.names, x[i])}, "reason": t["reason"].iat[i]})
    drop = [c for c in CASE if c not in _listed(cfg)]
    frames = [pd.DataFrame(r) for r in (rows, s2rows)]
    # with its header when empty: a reader finds the columns either way
    frames.append(pd.DataFrame(excluded, columns=[*CASE, "output", "point", "block", "run_id", *cfg.names, "reason"]))
    return tuple(f.drop(columns=[c for c in drop if c in f.columns]) for f in frames)


def _listed(cfg: StudyConfig) -> list[str]:
    return [c for c, k in zip(CASE, ("model", "frequency", "load")) if k in cfg.listed]


@dataclass
class StudyResult:
    out: Path
    indices: pd.DataFrame
    s2: pd.DataFrame
    excluded: pd.DataFrame
    runs: int
    sweep: dict
    wall_s: float
    files: list[str]


def run_study(cfg: StudyConfig, out, *, data=None, function=None, plot: bool = True, max_runs: int | None = None,
              max_memory: float | None = None, notify=None, **executor) -> StudyResult:
    """Sample, evaluate (the simulator into ``data``, or ``function``), analyse, write OUT.

    Refused before anything is sampled when the study's runs exceed ``max_runs`` or its memory
    ``max_memory`` (bytes; :func:`.limits.check_size`).  ``notify(line)`` gets the warnings
    (:func:`warnings.warn` when None): before the runs, where the box leaves the twitch
    (:mod:`.twitch`); after, indices that are not consistent."""
    if (data is None) == (function is None):
        raise InputError("a study evaluates either the simulator (--data DIR) or a function")
    check_size(cfg, max_runs, max_memory)
    notify = notify or _warn
    t0 = time.perf_counter()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {str(out)!r} is not a directory")
    x = sample(design_of(cfg))
    if function is None:
        for line in twitch_warnings(cfg.names, x, cfg.frequencies):
            notify(line)
    ev = evaluate_function(cfg, x, function) if function is not None else simulate_design(cfg, x, data, **executor)
    indices, s2, excluded = analyze_tables(cfg, x, ev)
    for line in index_warnings(indices):
        notify(line)
    files = write_study(cfg, out, x, ev, indices, s2, excluded, plot=plot)
    wall = time.perf_counter() - t0
    checks = {"not_converged": int((~indices["converged"]).sum()) if "converged" in indices else 0,
              "inconsistent": int((~indices["consistent"]).sum()) if "consistent" in indices else 0}
    _write_json(out / "study.json", {"config": asdict(cfg), "points": len(x), "cases": len(ev.tables),
                                     "sweep": ev.sweep, "excluded_points": len(excluded), "checks": checks,
                                     "wall_s": round(wall, 3)})
    return StudyResult(out, indices, s2, excluded, len(x) * len(ev.tables), ev.sweep, wall, files + ["study.json"])


def _warn(line: str) -> None:
    warnings.warn(line.removeprefix("warning: "), StudyWarning, stacklevel=3)


class StudyWarning(UserWarning):
    """A study's result to read with care (the twitch left, indices not consistent)."""


#: at most this many inconsistent indices are named one by one on stderr
NAMED = 8


def _where(r) -> str:
    fmt = {"model": "Model {}", "frequency_hz": "{} Hz", "load_N": "{} N"}
    return ", ".join(fmt[c].format(f"{r[c]:g}" if isinstance(r[c], float) else r[c]) for c in CASE if c in r)


def _num(v: float) -> str:
    """Two decimals, or two significant digits below 0.01 (an index near 0 still reads)."""
    return f"{v:.2f}" if abs(v) >= 0.01 or v == 0 else f"{v:.2g}"


def index_warnings(indices: pd.DataFrame) -> list[str]:
    """Lines for the indices a reader must not take at face value: S1 > 1 or S1 above ST beyond
    both intervals (neither is possible: the estimate is noise at this N, or biased by the blocks
    left out), and the count of indices not converged between N/2 and N."""
    lines = []
    if "consistent" in indices:
        bad = indices[~indices["consistent"].astype(bool)]
        for _, r in bad.head(NAMED).iterrows():
            where = _where(r)
            why = "S1 > 1" if r.S1 > 1 else "S1 > ST beyond both intervals"
            lines.append(f"warning: {where + ': ' if where else ''}{r.output} / {r.parameter}: S1 {_num(r.S1)} ± "
                         f"{_num(r.S1_conf)}, ST {_num(r.ST)} ± {_num(r.ST_conf)} ({why}); S1 is a share of the variance "
                         f"(at most 1) and a part of ST, so this estimate is noise at this N (or biased by "
                         f"left-out blocks): raise sensitivity.samples")
        if len(bad) > NAMED:
            lines.append(f"warning: {len(bad) - NAMED} more indices like these (indices.csv column consistent)")
    if "converged" in indices:
        n = int((~indices["converged"].astype(bool)).sum())
        if n:
            lines.append(f"warning: {n} of {len(indices)} indices not converged: they moved from N/2 to N by more "
                         f"than their 95 % interval (indices.csv column converged); raise sensitivity.samples")
    return lines


def write_study(cfg, out: Path, x, ev: Evaluation, indices, s2, excluded, plot: bool = True) -> list[str]:
    from musclepipe.pipeline.io import write_atomic

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create --out {str(out)!r}: {exc.strerror or exc}") from None
    pts = []
    for case, t in ev.tables.items():
        frame = pd.DataFrame(x, columns=cfg.names)
        frame.insert(0, "point", np.arange(len(x)))
        for c, v in zip(CASE, case):
            frame[c] = v
        pts.append(pd.concat([frame, t.reset_index(drop=True)], axis=1))
    files = {"indices.csv": indices, "points.csv": pd.concat(pts, ignore_index=True), "excluded.csv": excluded}
    if cfg.method == "sobol" and cfg.second_order:
        files["s2.csv"] = s2
    for name, frame in files.items():
        # shortest round-trip floats: points.csv analysed again gives the same indices
        write_atomic(out / name, lambda tmp, frame=frame: frame.to_csv(tmp, index=False))
    names = list(files)
    if plot:
        from musclepipe.studies.sensitivity.plot import plot_indices

        drawn = [f.name for f in plot_indices(indices, out, cfg.method, title=cfg.name)]
        for stale in out.glob("indices*.png"):  # an earlier study's figures in this OUT: not of these indices
            if stale.name not in drawn:
                stale.unlink()
        names += drawn
    return names


def _write_json(path: Path, obj) -> None:
    from musclepipe.pipeline.io import write_atomic

    text = json.dumps(obj, indent=1, default=str)
    write_atomic(path, lambda tmp: Path(tmp).write_text(text))
