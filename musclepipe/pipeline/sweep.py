"""``musclepipe.sweep(config, data, ...)``: a sweep from Python in one call.

The same as ``musclepipe sweep CONFIG [OVERRIDE...] --data DIR``: load the config (a TOML path,
or the ``[sweep]`` table as a dict), apply Hydra-style overrides, expand it into runs and run what
is missing into ``data``; return the :class:`~musclepipe.pipeline.execute.Summary`.  The results
are read back as the CLI's are: ``pandas.read_parquet(DIR / "summary")`` (a row per run, its
parameters and points) and :func:`musclepipe.pipeline.load_run` (one run's samples).  The steps
one at a time are :mod:`musclepipe.pipeline`'s ``load_config``, ``expand``, ``run_sweep``.
"""

from __future__ import annotations

import os
from typing import Mapping, Sequence


def sweep(config: str | os.PathLike | Mapping, data: str | os.PathLike, overrides: Sequence[str] = (), *,
          jobs: int | None = None, force: bool = False, **options):
    """Run the sweep ``config`` into the data directory ``data``; return its Summary.

    ``config``: a TOML path, ``{"sweep": {...}}`` or the ``[sweep]`` table itself;
    ``overrides``: e.g. ``["models=4", "se_stiffness=1500,3000"]``; ``jobs``: worker processes
    (default all cores; 1 runs in this process); ``options``: the rest of
    :func:`~musclepipe.pipeline.execute.run_sweep`'s (``chunk_size``, ``dask_local``, ...)."""
    from musclepipe.pipeline.config import config_from_dict, load_config
    from musclepipe.pipeline.execute import run_sweep

    if isinstance(config, Mapping):
        cfg = config_from_dict(dict(config) if "sweep" in config else {"sweep": dict(config)}, list(overrides))
    else:
        cfg = load_config(config, list(overrides))
    return run_sweep(cfg, None, data, jobs=jobs, force=force, **options)  # its runs made lazily
