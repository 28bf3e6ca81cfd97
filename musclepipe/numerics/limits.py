"""Resource limits, stated and checked before any work starts.

* Memory: a call's results are ``runs x kept columns x samples x 8`` bytes (plus the sample times
  and the kernel's working memory, which grows with ``filter_taps``).  They must fit in the
  memory budget: by default :data:`BUDGET_FRACTION` of the memory the system reports available
  (``MemAvailable`` in /proc/meminfo, else ``os.sysconf``), or ``MUSCLEPIPE_MEMORY_BUDGET``
  (bytes, or with a suffix: ``512M``, ``8G``).  Otherwise the call is refused with the estimate,
  before anything is allocated: ``duration 1e6 s needs 152 GB ...``.
* Substeps: at most :data:`MAX_SUBSTEPS` RK4 steps per sample interval.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import re

from musclepipe.errors import InputError

#: RK4 steps per sample interval, at most.  At 1e6 the step is filter_period / 1e6 (1e-10 s with
#: thesis values), a million times shorter than the stable step auto_substeps picks for the
#: thesis (one step, |h lambda| = 0.98): more steps only add round-off.  And the time of one
#: sample interval of one run at this limit (time it with ``simulate(1, 100, duration=0.001,
#: substeps=100000)``) bounds how long a stop request waits for the kernel's next sample hit (:mod:`musclepipe.numerics.watch`).
MAX_SUBSTEPS = 1_000_000

#: Share of the available memory a call may plan to use when MUSCLEPIPE_MEMORY_BUDGET is unset.
BUDGET_FRACTION = 0.5

BUDGET_ENV = "MUSCLEPIPE_MEMORY_BUDGET"

#: Calls that need at most this much are not checked against the available memory (unless
#: MUSCLEPIPE_MEMORY_BUDGET is set): any machine that runs Python has it.
UNCHECKED_BYTES = 64 << 20

#: How many times its results' size a caller holds at its peak (see :func:`holding`).
_factor: contextvars.ContextVar[float] = contextvars.ContextVar("musclepipe_memory_factor", default=1.0)
_SUFFIX = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}


def _available_bytes() -> int:
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return 4 << 30  # no way to ask: assume a small machine


def memory_budget() -> int:
    """Bytes a call may plan to use: MUSCLEPIPE_MEMORY_BUDGET, else BUDGET_FRACTION of what is available."""
    raw = os.environ.get(BUDGET_ENV)
    if raw is None or not raw.strip():
        return int(BUDGET_FRACTION * _available_bytes())
    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([KMGT]?)i?B?\s*", raw, flags=re.IGNORECASE)
    if not m:
        raise InputError(f"{BUDGET_ENV}={raw!r} is not a size in bytes (e.g. 8G, 512M, 1000000)")
    return int(float(m.group(1)) * _SUFFIX[m.group(2).upper()])


def human(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000 or unit == "PB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} PB"  # pragma: no cover - the loop returns


def kernel_working_bytes(taps: float) -> float:
    """The kernel's working rows (state, filter rings of filter_taps, tables) of one LANES block."""
    from musclepipe.numerics.working import LANES

    return (1024 + 2 * taps) * LANES * 8 + (1 << 20)


@contextlib.contextmanager
def holding(factor: float):
    """Within this block the memory checks count ``factor`` times each call's results: for a
    caller that also converts them (``musclepipe run`` writes Parquet and reads the points
    from the frame: peak 1.06 x the results at 200 s, ``/usr/bin/time -f %M musclepipe run -m 1
    -f 100 -T 200 -o x.parquet`` against ``-T 1``)."""
    token = _factor.set(factor)
    try:
        yield
    finally:
        _factor.reset(token)


def needed_bytes(n_columns: int, n_samples: float, taps: float) -> float:
    """The memory a call plans to use: its results (``n_samples`` of all its runs together, each
    with ``n_columns`` and the sample times), times the caller's factor (:func:`holding`), and
    the kernel's working memory."""
    return _factor.get() * (n_columns + 1) * float(n_samples) * 8 + kernel_working_bytes(taps)


def fits(need: float) -> bool:
    """Whether ``need`` bytes are within the budget (a small need is not checked, as below)."""
    return (need <= UNCHECKED_BYTES and BUDGET_ENV not in os.environ) or need <= memory_budget()


def check_memory(what: str, n_columns: int, n_samples: float, taps: float, *,
                 hint: str = "pass fewer columns, a shorter duration or a larger filter_period") -> None:
    """Refuse (InputError) a call whose results (``n_samples`` of all its runs together, each
    with ``n_columns`` and the sample times) and working memory exceed the budget."""
    work = kernel_working_bytes(taps)
    need = needed_bytes(n_columns, n_samples, taps)
    n_columns += 1  # the sample times
    if need <= UNCHECKED_BYTES and BUDGET_ENV not in os.environ:
        return  # a thesis run (1.6 MB): not worth reading /proc/meminfo for each
    budget = memory_budget()
    if need > budget:
        also = f", {human(work)} of them the kernel's filter rings (filter_taps={taps:g})" if work > need / 2 else ""
        raise InputError(f"{what} needs {human(need)} for {n_columns} columns of {n_samples:.3g} samples{also}; "
                         f"the budget is {human(budget)} ({BUDGET_ENV} or {BUDGET_FRACTION:.0%} of available "
                         f"memory): {hint}")
