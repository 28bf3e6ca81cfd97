"""Ctrl-C and SIGTERM during a sweep: noted, never raised inside library code.

Python's default SIGINT handler raises ``KeyboardInterrupt`` wherever the main thread happens
to be: in a ``concurrent.futures`` pool's bookkeeping, in a queue's lock, in the shutdown that
the first signal started.  Two signals 0.01-0.15 s apart did that, and left the pool's workers
waiting on its queue lock while the parent waited to join them, forever.  So a sweep installs
:class:`StopRequest` as the handler of both signals for its whole length: a signal only sets a
flag (and counts), and the sweep loop looks at the flag between short waits.  The first
signal asks for a stop (running chunks may finish, for :data:`musclepipe.pipeline.execute.GRACE_S`);
a second one asks to hurry (the workers are killed now; every file is atomic, so nothing half
written is seen); any further ones change nothing.

Only inside :meth:`StopRequest.raising` (a chunk computed in this process, ``--jobs 1``) does
the first signal raise ``KeyboardInterrupt``, so that a long kernel call there is cut short
(:mod:`musclepipe.numerics.watch`); the later ones never raise.  Raised inside a C callback
(numba's LLVM object cache calls Python while it loads or compiles a kernel), the exception cannot
leave the callback: Python would print it as "Exception ignored ..." with a traceback and go on.
So the block takes such a ``KeyboardInterrupt`` (:func:`sys.unraisablehook`) silently and raises
it itself when it ends.  An object whose construction the interrupt cut short can fail in its
finaliser when it is collected, later; once a stop is requested that is taken silently too, for
as long as the handlers are installed (and on to the exit of a command that exits 130).

A signal that was ignored when the sweep began (``nohup``, a background job's SIGINT) stays
ignored.  The handlers can be installed only from the main thread; elsewhere no signal reaches
the sweep anyway.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time

SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM") if hasattr(signal, name))


class StopRequest:
    """What signals arrived: ``count``, the first one's ``signum`` and time (``first_at``)."""

    def __init__(self) -> None:
        self.count = 0
        self.signum: int | None = None
        self.first_at: float | None = None
        self._raising = 0

    @property
    def requested(self) -> bool:
        return self.count > 0

    @property
    def hurry(self) -> bool:
        """A second signal: stop now, do not wait for running chunks."""
        return self.count > 1

    def request(self, signum: int = 0) -> None:
        """Note a stop, as a signal does (also for a caller's own reasons)."""
        self.count += 1
        if self.count == 1:
            self.signum, self.first_at = signum, time.monotonic()

    def interrupted(self) -> None:
        """A ``KeyboardInterrupt`` was caught: a stop, unless it came from our own handler (then
        the stop is noted already)."""
        if not self.requested:
            self.request(signal.SIGINT)

    def handler(self, signum, frame) -> None:
        self.request(signum)
        if self.count == 1 and self._raising:
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def raising(self):
        """Inside this block the first signal raises ``KeyboardInterrupt`` (only the first)."""
        if self.requested:
            raise KeyboardInterrupt
        outer = sys.unraisablehook
        self._raising += 1
        sys.unraisablehook = self._hook(outer)
        try:
            yield
        finally:
            self._raising -= 1
            sys.unraisablehook = outer
        if self.requested:  # the stop's KeyboardInterrupt was taken by a C callback: raised here
            raise KeyboardInterrupt

    def _hook(self, outer):
        """An unraisable-exception hook that, once a stop is requested, takes silently the stop's
        own ``KeyboardInterrupt`` and what a finaliser raises: an object whose construction the
        stop cut short (an LLVM reference without its pointer) fails in ``__del__`` when it is
        collected, possibly after the block.  Anything else goes to ``outer``, as Python would
        say it."""
        def hook(unraisable) -> None:
            if self.requested and (isinstance(unraisable.exc_value, KeyboardInterrupt)
                                   or getattr(unraisable.object, "__name__", None) == "__del__"):
                return
            outer(unraisable)

        return hook

    @contextlib.contextmanager
    def installed(self, ignore_after_stop: bool = False):
        """Be the SIGINT and SIGTERM handler inside the block (main thread only; a signal that
        is ignored stays ignored), and the unraisable-exception hook (:meth:`_hook`).  The
        previous handlers and hook come back afterwards, unless
        ``ignore_after_stop`` and a signal came: a command about to exit 130 then ignores both,
        so that a later signal can neither raise while it prints nor kill it while it exits
        (Python's finalisation puts SIG_DFL back in place of a Python handler, not of SIG_IGN)."""
        previous = {}
        if threading.current_thread() is threading.main_thread():
            for sig in SIGNALS:
                old = signal.getsignal(sig)
                if old is not signal.SIG_IGN:
                    previous[sig] = signal.signal(sig, self.handler)
        outer = sys.unraisablehook
        sys.unraisablehook = self._hook(outer)
        try:
            yield self
        finally:
            for sig, old in previous.items():
                signal.signal(sig, signal.SIG_IGN if ignore_after_stop and self.requested else old)
            if not (ignore_after_stop and self.requested):  # else kept for the exit, as the signals
                sys.unraisablehook = outer
