"""Output buffers of the kernel calls, reused once nothing refers to them any more.

The frames :func:`musclepipe.simulate` and :func:`musclepipe.simulate_batch` return are views
of the kernel's output buffer (no copy).  On this VM the first write of freshly allocated memory
costs more, often many times more, than writing memory touched before (page faults; `make
bench`, rows "first write of a fresh 19-column buffer" and "the same writes into touched
memory"), and glibc gives freed buffers of
this size back to the system.  So buffers are taken from a pool: one whose results have all been
dropped is handed to the next kernel call that fits in it, and a loop over batches (a sweep, a
parameter scan in a notebook) writes memory it has touched before.

A buffer is free when nothing but the pool refers to it: every numpy view of it, and so every
frame column, array or Arrow buffer built on one without a copy, holds a reference to it through
``.base``.  The pool tracks at most :data:`MAX_BYTES` of buffers (in use or free); larger
demands get plain arrays, so at most that much memory stays allocated after the caller has
dropped every result.  Set ``musclepipe.numerics.buffers.MAX_BYTES = 0`` to turn the pool off.
"""

from __future__ import annotations

import math
import sys
import threading

import numpy as np

#: Bytes of buffers the pool tracks, in use or free (the most it keeps after results are dropped).
MAX_BYTES = 128 << 20

_owners: list[np.ndarray] = []
_lock = threading.Lock()


def _is_free(i: int) -> bool:
    # the only references: the pool's list and getrefcount's argument
    return sys.getrefcount(_owners[i]) <= 2


def _drop_free(limit: int) -> int:
    """Drop free buffers, the largest first, until the tracked bytes are within limit (or none
    is free); returns the tracked bytes (caller holds the lock)."""
    tracked = sum(a.nbytes for a in _owners)
    for i in sorted((i for i in range(len(_owners)) if _is_free(i)), key=lambda i: -_owners[i].size):
        if tracked <= limit:
            break
        tracked -= _owners[i].nbytes
        _owners[i] = None  # type: ignore[call-overload]
    _owners[:] = [a for a in _owners if a is not None]
    return tracked


def take(shape: tuple[int, ...]) -> np.ndarray:
    """An uninitialised float64 array of this shape: on a free buffer of the pool that holds it
    (and is at most twice its size), else newly allocated (and tracked while the pool has room)."""
    n = math.prod(shape)
    if n == 0:
        return np.empty(shape)
    with _lock:
        if sum(a.nbytes for a in _owners) > MAX_BYTES:  # MAX_BYTES was lowered: give free ones back
            _drop_free(MAX_BYTES)
        pick = -1
        for i in range(len(_owners)):
            size = _owners[i].size
            if n <= size <= 2 * n and (pick < 0 or size < _owners[pick].size) and _is_free(i):
                pick = i
        if pick >= 0:
            return _owners[pick][:n].reshape(shape)
        tracked = sum(a.nbytes for a in _owners)
        if tracked + 8 * n > MAX_BYTES:  # make room
            tracked = _drop_free(MAX_BYTES - 8 * n)
        owner = np.empty(n)
        if tracked + owner.nbytes <= MAX_BYTES:
            _owners.append(owner)
        return owner.reshape(shape)


def held_bytes() -> tuple[int, int]:
    """(bytes of tracked buffers, of those the free ones)."""
    with _lock:
        return (sum(a.nbytes for a in _owners),
                sum(_owners[i].nbytes for i in range(len(_owners)) if _is_free(i)))
