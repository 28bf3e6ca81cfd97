"""Compile every kernel variant into numba's on-disk cache up front (``musclepipe compile``).

numba compiles the kernel once per set of model parts (the parts are compile-time flags, see
:mod:`musclepipe.numerics.kernel`; times in docs/performance.md), on first use, and caches the machine code next to the
module.  A pipeline that starts several processes at once (``make reproduce`` runs two) would
otherwise compile the same variants in each of them.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

from musclepipe.model.catalogue import MODELS


def variants() -> list[tuple[int, tuple[bool, bool]]]:
    """(first model with these parts, (fl, spindle)) for each distinct kernel (fv and the hard stop
    are run-time switches, see :mod:`musclepipe.numerics.kernel`)."""
    seen: dict[tuple[bool, bool], int] = {}
    for m in MODELS.values():
        seen.setdefault((m.fl, m.spindle), m.number)
    return [(n, parts) for parts, n in seen.items()]


def compile_model(model: int) -> int:
    """Run the model for a few samples (compiles its kernel or loads it from the cache; simulate,
    simulate_batch and summarize_batch share it), as a summary: no frame, so a summaries-only
    sweep that warms its kernels here never loads pandas."""
    from musclepipe.numerics.batch_summary import summarize_batch
    from musclepipe.numerics.solve import RunSpec

    summarize_batch(model, [RunSpec(100)], duration=3e-4)
    return model


def compile_all(jobs: int = 2) -> list[tuple[int, tuple[bool, bool]]]:
    """Compile every variant, ``jobs`` processes at a time; returns the variants."""
    todo = variants()
    if jobs <= 1:
        for model, _ in todo:
            compile_model(model)
        return todo
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        list(pool.map(compile_model, [m for m, _ in todo]))
    return todo
