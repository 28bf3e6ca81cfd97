"""How a sweep runs, as one value (:class:`SweepOptions`), apart from what it runs (the config)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SweepOptions:
    """How a sweep runs, not what it runs (the runs and their bits are the config's): the
    executor (``jobs`` processes, or a Dask ``scheduler`` address, a loopback cluster of
    ``dask_local`` workers, or a ``dask_cluster`` object), ``force`` (recompute complete runs),
    ``chunk_size``, a ``progress`` display, ``heal`` first, and the ``max_runs`` guard.
    :func:`run_sweep` takes them as keywords or as one value (``options=``)."""

    jobs: int | None = None
    force: bool = False
    scheduler: str | None = None
    dask_local: int | None = None
    dask_cluster: object = None
    chunk_size: int | None = None
    progress: object = None
    heal: bool = True
    max_runs: int | None = None

    @property
    def on_dask(self) -> bool:
        return self.dask_cluster is not None or self.scheduler is not None or self.dask_local is not None


__all__ = ["SweepOptions"]
