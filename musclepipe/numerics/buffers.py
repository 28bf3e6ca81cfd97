"""Output buffers of the kernel calls: new memory for every call, or a :class:`Workspace` that
the caller owns and lends to one :func:`musclepipe.simulate_batch` call after another.

The frames :func:`musclepipe.simulate` and :func:`musclepipe.simulate_batch` return are views of
the kernel's output buffer (no copy, :mod:`musclepipe.numerics.frames`).  By default every call
writes into memory of its own, so a result never changes because of a later call.

The first write of fresh memory costs more here than writing memory touched before (page
faults; docs/performance.md, ``python benchmarks/bench_kernel.py``, rows "first write of a
fresh 19-column buffer" and "the same writes into touched memory").  glibc mostly hands the
memory of dropped results to the next call of the same size without a fault, but not above its
mmap threshold (32 MB) or after it gave the memory back to the system.  A loop over batches
whose results it consumes before the next batch (a sweep writing each batch to Parquet, a
parameter scan in a notebook) can make sure by passing one workspace to every call::

    ws = Workspace()
    for loads in chunks:
        results = simulate_batch(4, [RunSpec(100, x) for x in loads], workspace=ws)
        consume(results)  # before the next call: it writes over these frames

The results of a call that used a workspace hold until the next call with the same workspace,
which writes its own results into the same memory (the earlier frames may then show the new
numbers).  One call at a time per workspace; copy a frame (``df.copy()``) to keep it longer.
"""

from __future__ import annotations

import math

import numpy as np

from musclepipe.errors import InputError


class Workspace:
    """Output memory that simulate_batch calls reuse one after another (see the module's
    docstring): the buffers a call took are handed out again, in the same order, to the next
    call, and grow when a call needs more."""

    def __init__(self) -> None:
        self._buffers: list[np.ndarray] = []
        self._next = 0

    def rewind(self) -> None:
        """Start a new call: its buffers are those of the last call (whose results it overwrites)."""
        self._next = 0

    def take(self, shape: tuple[int, ...]) -> np.ndarray:
        """An uninitialised float64 array of this shape: the next buffer of the last call if it
        is large enough, else a new one in its place (memory of the call before this one)."""
        n = math.prod(shape)
        i = self._next
        self._next += 1
        if i == len(self._buffers):
            self._buffers.append(np.empty(n))
        elif self._buffers[i].size < n:
            self._buffers[i] = np.empty(n)
        return self._buffers[i][:n].reshape(shape)

    @property
    def nbytes(self) -> int:
        """Bytes of memory held."""
        return sum(b.nbytes for b in self._buffers)


def take(shape: tuple[int, ...], workspace: Workspace | None = None) -> np.ndarray:
    """An uninitialised float64 array of this shape: from ``workspace`` if given, else new."""
    if workspace is None:
        return np.empty(shape)
    return workspace.take(shape)


def rewind(workspace: Workspace | None) -> None:
    """Start a call with ``workspace`` (None: new memory): its buffers go to this call."""
    if workspace is None:
        return
    if not isinstance(workspace, Workspace):
        raise InputError(f"workspace {workspace!r} is not a musclepipe.numerics.buffers.Workspace")
    workspace.rewind()
