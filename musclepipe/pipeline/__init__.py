"""Sweeps: a TOML config (+ Hydra overrides) -> a cached, resumable, provenance-tracked
hive-partitioned Parquet dataset, run in-process, on a local process pool or on Dask.

    cfg = load_config("configs/quick-release.toml", ["frequencies=100"])
    runs = expand(cfg)                     # each with its content-addressed run_id
    summary = run_sweep(cfg, runs, "data/sweeps", jobs=2)
    ds = dataset("data/sweeps")            # pyarrow.dataset over DIR/runs

Modules: config (the TOML schema and its validation), axes (what each axis may hold, ranges),
overrides (Hydra's grammar via hydra-core, and applying overrides), expand (config -> runs and
their ids), plan (a sweep's runs made a block at a time; ids as uint64), chunks (runs grouped for
one kernel call; what a worker does), executors (concurrent.futures executors: inline, process
pool, Dask), execute (the sweep loop), locks (one sweep at a time per data directory), record
(the manifest, its runs as Parquet row groups), duplicates (repeated summary rows, for verify),
store (the data directory), io (the one Parquet writer and metadata reader, atomic files),
provenance.

The names below are loaded on first use (PEP 562), so ``import musclepipe.pipeline`` costs
nothing until one is used: pyarrow, pandas, hydra and distributed load only where they are needed.

May import: :mod:`musclepipe.errors`, :mod:`musclepipe.model`, :mod:`musclepipe.numerics`, and
numpy, pandas, pyarrow, dask/distributed.  Never a higher layer (analysis, cli);
``tests/test_layers.py`` checks this.
"""

from __future__ import annotations

import importlib
import sys
import types

_WHERE = {
    "ConfigError": "errors", "OverrideError": "errors",
    "Grid": "config", "Output": "config", "SweepConfig": "config", "config_from_dict": "config",
    "load_config": "config",
    "Summary": "execute", "SweepOptions": "sweep_options", "run_sweep": "execute",
    "Run": "expand", "expand": "expand", "make_run": "expand", "run_id_of": "expand", "Plan": "plan",
    "parse_override": "overrides",
    "read_metadata": "io", "write_parquet": "io",
    "complete_ids": "store", "dataset": "store", "failed_ids": "store", "load_run": "store",
    "read_manifests": "store", "runs_index": "store",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    globals()[name] = value  # the next lookup does not come here
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))


class _Package(types.ModuleType):
    """Loading the submodule ``expand`` makes the import system bind it to this package's
    attribute ``expand``; the public ``expand`` is the function (as it was when this package
    imported it eagerly), so that binding is ignored."""

    def __setattr__(self, name, value):
        if name == "expand" and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
