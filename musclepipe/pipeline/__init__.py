"""Sweeps: a TOML config (+ Hydra-style overrides) -> a cached, resumable, provenance-tracked
hive-partitioned Parquet dataset, run in-process, on a local process pool or on Dask.

    cfg = load_config("configs/quick-release.toml", ["frequencies=100"])
    runs = expand(cfg)                     # each with its content-addressed run_id
    summary = run_sweep(cfg, runs, "data/sweeps", jobs=2)
    ds = dataset("data/sweeps")            # pyarrow.dataset over DIR/runs

Holds configs (``config``, ``overrides``), their expansion into runs (``expand``), executors
(``execute``), the data directory (``store``), Parquet files (``io``) and provenance
(``provenance``: git state and package versions, "unknown"/None outside a checkout).

May import: :mod:`musclepipe.errors`, :mod:`musclepipe.model`, :mod:`musclepipe.numerics`, and
numpy, pandas, pyarrow, dask/distributed.  Never a higher layer (analysis, cli);
``tests/test_layers.py`` checks this.
"""

from musclepipe.pipeline.config import (
    ConfigError,
    Grid,
    Output,
    SweepConfig,
    config_from_dict,
    load_config,
)
from musclepipe.pipeline.execute import Summary, run_sweep
from musclepipe.pipeline.expand import Run, expand, make_run, run_id_of
from musclepipe.pipeline.overrides import OverrideError, parse_override
from musclepipe.pipeline.store import (
    complete_ids,
    dataset,
    failed_ids,
    load_run,
    read_manifests,
    run_metadata,
    runs_index,
)

__all__ = [
    "ConfigError", "Grid", "Output", "SweepConfig", "config_from_dict", "load_config", "Summary", "run_sweep",
    "Run", "expand", "make_run", "run_id_of", "OverrideError", "parse_override", "complete_ids", "dataset",
    "failed_ids", "load_run", "read_manifests", "run_metadata", "runs_index",
]
