"""A long kernel call that still honours signals, in whichever thread it runs.

CPython runs a signal's Python handler (``KeyboardInterrupt`` for SIGINT) only in the main
thread and only between bytecodes, so while the main thread sits in one compiled kernel call a
signal waits until the call returns.  :func:`call_watched` therefore runs a long call in a worker
thread (the kernel is compiled with ``nogil=True``, so it runs while the main thread holds the
GIL) and waits for it in short joins, between which the handler runs.  When the handler raises,
the kernel is asked to stop at its next sample hit (``Output.stop``, checked by
:func:`musclepipe.numerics.lanes.run_lanes`), the worker is joined and the exception goes on to
the caller: nothing keeps computing behind its back.  One sample interval is bounded
(:data:`musclepipe.numerics.limits.MAX_SUBSTEPS`), so the stop comes within about a second.

Short calls (most of them: a thesis run is ~10 ms) are made directly: a thread costs ~0.1 ms.

Work that runs kernel calls in threads of its own (``identify``'s multi-start fit) is out of
reach of the main thread's exception: :func:`cancel_all` sets the stop flag of every kernel call
running now, in any thread, and makes new ones raise :class:`Cancelled` until :func:`reset`.
"""

from __future__ import annotations

import threading
from typing import Callable

import numpy as np

#: Estimated RK4 lane-steps of a call above which it runs in a watched thread (~0.1 s of work).
WATCH_STEPS = 1_000_000

#: Seconds between two looks at the worker: the longest a signal waits for its handler.
POLL_S = 0.05


class Cancelled(KeyboardInterrupt):
    """A kernel call in any thread refused or cut short by :func:`cancel_all`."""


#: the ``stop`` flags of the kernel calls running now, in any thread (id -> flag), and whether
#: :func:`cancel_all` was called: a signal handler in the main thread stops them all at once
_running: dict[int, np.ndarray] = {}
_cancelled = threading.Event()


def cancel_all() -> None:
    """Stop every kernel call running in any thread at its next sample hit, and refuse new ones
    (:class:`Cancelled`) until :func:`reset`: what a signal handler calls when the work runs in
    threads of its own (``musclepipe identify``'s fit), which no ``KeyboardInterrupt`` reaches."""
    _cancelled.set()
    for flag in list(_running.values()):
        flag[0] = 1


def reset() -> None:
    """Allow kernel calls again after :func:`cancel_all` (the cancelled work has ended)."""
    _cancelled.clear()


def call_watched(fn: Callable[[], None], stop: np.ndarray, steps: float) -> None:
    """Run ``fn()`` (a kernel call that watches ``stop``) so that signals are handled meanwhile."""
    if _cancelled.is_set():
        raise Cancelled
    _running[id(stop)] = stop
    try:
        _call_watched(fn, stop, steps)
    finally:
        _running.pop(id(stop), None)
    if _cancelled.is_set():  # stopped part-way: its results are not a run's
        raise Cancelled


def _call_watched(fn: Callable[[], None], stop: np.ndarray, steps: float) -> None:
    if steps < WATCH_STEPS or threading.current_thread() is not threading.main_thread():
        fn()  # signals are delivered to the main thread only: elsewhere a thread would not help
        return
    failure: list[BaseException] = []
    done = threading.Event()  # not Thread.join: an interrupted join marks a live thread stopped (bpo-45274)

    def work() -> None:
        try:
            fn()
        except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread below
            failure.append(exc)
        finally:
            done.set()

    worker = threading.Thread(target=work, name="musclepipe-kernel", daemon=True)
    worker.start()
    try:
        while not done.wait(POLL_S):
            pass
    except BaseException:
        stop[0] = 1  # the kernel returns at its next sample hit
        _wait_quietly(done)
        raise
    if failure:
        raise failure[0]


def _wait_quietly(done: threading.Event) -> None:
    """Wait for a stopped worker to say it is done, ignoring further signals (a second Ctrl-C
    must not leave the kernel writing into memory the caller is about to drop)."""
    while not done.is_set():
        try:
            done.wait(POLL_S)
        except BaseException:  # noqa: BLE001, S112 - the first signal is already on its way
            continue
