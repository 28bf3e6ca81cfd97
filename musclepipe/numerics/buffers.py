"""Output buffers of the kernel calls, reused once nothing refers to them any more.

The frames :func:`musclepipe.simulate` and :func:`musclepipe.simulate_batch` return are views
of the kernel's output buffer (no copy, :mod:`musclepipe.numerics.frames`).  The first write of
fresh memory costs more here, often many times more, than writing memory touched before (page
faults; ``python benchmarks/bench_kernel.py``, rows "first write of a fresh 19-column buffer"
and "the same writes into touched memory"), and glibc gives buffers above its mmap threshold
(32 MB at most) back to the system when they are freed.  So buffers come from a pool: one whose
results have all been dropped is handed to the next kernel call that fits in it, and a loop
over batches (a sweep, a parameter scan in a notebook) writes memory it has touched before.

How the pool knows that a buffer is free, without asking CPython for reference counts: each
call gets its buffer through a new :class:`_Lease`, an object that shows numpy the buffer's
memory (the ``__array_interface__`` protocol).  The array numpy makes of it has the lease as
its ``base``, and every array, frame column or Arrow buffer built on it without a copy keeps
the lease alive through its chain of bases (numpy keeps alive the object that holds an
array's memory).  When the last of them is gone the lease is collected, and a
:func:`weakref.finalize` callback gives the buffer back to the pool.  So a result never changes
because a later call reused its memory: the memory is reused only after nothing can read it.

The pool tracks at most :data:`MAX_BYTES` of buffers (leased or free); larger demands get plain
arrays, so at most that much memory stays allocated after the caller has dropped every result.
Set ``musclepipe.numerics.buffers.MAX_BYTES = 0`` to turn the pool off.
"""

from __future__ import annotations

import collections
import math
import threading
import weakref

import numpy as np

#: Bytes of buffers the pool tracks, leased or free (the most it keeps after results are dropped).
MAX_BYTES = 128 << 20

_free: list[np.ndarray] = []  # tracked buffers nothing refers to
_leased_bytes = 0
#: Buffers whose lease was collected, appended by the finalizers (in whichever thread dropped
#: the last reference, maybe while take() holds the lock: a deque appends without one).
_returned: collections.deque[np.ndarray] = collections.deque()
_lock = threading.Lock()


class _Lease:
    """The owner of one call's output memory, as numpy sees it (see the module docstring)."""

    __slots__ = ("__array_interface__", "__weakref__")

    def __init__(self, buffer: np.ndarray, shape: tuple[int, ...]) -> None:
        # the buffer itself stays alive in the finalizer's arguments, then in the pool
        self.__array_interface__ = {"data": (buffer.__array_interface__["data"][0], False), "shape": shape,
                                    "typestr": buffer.dtype.str, "version": 3}


def _give_back(buffer: np.ndarray) -> None:
    _returned.append(buffer)


def _collect_returned() -> None:
    """Move returned buffers to the free list (caller holds the lock)."""
    global _leased_bytes
    while _returned:
        buffer = _returned.popleft()
        _leased_bytes -= buffer.nbytes
        _free.append(buffer)


def _drop_free(limit: int) -> int:
    """Drop free buffers, the largest first, until the tracked bytes are within limit (or none
    is free); returns the tracked bytes (caller holds the lock)."""
    _free.sort(key=lambda b: b.size)
    tracked = _leased_bytes + sum(b.nbytes for b in _free)
    while _free and tracked > limit:
        tracked -= _free.pop().nbytes
    return tracked


def take(shape: tuple[int, ...]) -> np.ndarray:
    """An uninitialised float64 array of this shape: on a free buffer of the pool that holds it
    (and is at most twice its size), else newly allocated (and tracked while the pool has room)."""
    global _leased_bytes
    n = math.prod(shape)
    if n == 0:
        return np.empty(shape)
    with _lock:
        _collect_returned()
        tracked = _drop_free(MAX_BYTES)  # a no-op unless MAX_BYTES was lowered
        fits = [i for i, b in enumerate(_free) if n <= b.size <= 2 * n]
        if fits:
            buffer = _free.pop(min(fits, key=lambda i: _free[i].size))
        else:
            if tracked + 8 * n > MAX_BYTES:  # make room
                tracked = _drop_free(MAX_BYTES - 8 * n)
            if tracked + 8 * n > MAX_BYTES:
                return np.empty(shape)  # not tracked: freed as usual once dropped
            buffer = np.empty(n)
        _leased_bytes += buffer.nbytes
    lease = _Lease(buffer, shape)
    weakref.finalize(lease, _give_back, buffer).atexit = False
    return np.asarray(lease)


def held_bytes() -> tuple[int, int]:
    """(bytes of tracked buffers, of those the free ones)."""
    with _lock:
        _collect_returned()
        free = sum(b.nbytes for b in _free)
        return _leased_bytes + free, free
