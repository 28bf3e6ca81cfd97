"""The stop that SIGINT and SIGTERM request in a sweep (musclepipe.pipeline.interrupts): inside
``raising()`` the first signal raises KeyboardInterrupt, also when it lands inside a C callback
(numba's LLVM object cache calls Python while it loads a kernel), and never as a printed
"Exception ignored" traceback."""

from __future__ import annotations

import ctypes
import os
import signal
import sys

import pytest

from musclepipe.pipeline.interrupts import StopRequest

CALLBACK = ctypes.CFUNCTYPE(None)


def _signal_inside_a_c_callback(sig=signal.SIGINT) -> None:
    """A C function (ctypes' trampoline) calling back into Python, which is signalled there:
    the handler's KeyboardInterrupt is raised inside the callback and cannot leave it."""
    def body():
        os.kill(os.getpid(), sig)
        for _ in range(1000):  # the handler runs at the next bytecodes, still inside the callback
            pass

    cb = CALLBACK(body)
    cb()


def test_a_stop_inside_a_c_callback_is_raised_when_the_block_ends_without_a_traceback(capfd, monkeypatch):
    said = []
    monkeypatch.setattr(sys, "unraisablehook", said.append)  # what Python would print
    stop = StopRequest()
    with stop.installed():
        with pytest.raises(KeyboardInterrupt):
            with stop.raising():
                _signal_inside_a_c_callback()
                after = True  # the callback swallowed it: the block goes on, then raises
    assert after and stop.requested and stop.signum == signal.SIGINT
    assert said == [] and "Exception ignored" not in capfd.readouterr().err
    assert sys.unraisablehook == said.append  # put back


def test_an_unrelated_unraisable_error_is_still_reported(monkeypatch):
    said = []
    monkeypatch.setattr(sys, "unraisablehook", said.append)
    stop = StopRequest()

    def body():
        raise ValueError("not a stop")

    with stop.installed(), stop.raising():
        CALLBACK(body)()
    assert [type(u.exc_value) for u in said] == [ValueError] and not stop.requested


def test_outside_raising_a_signal_is_only_noted():
    stop = StopRequest()
    with stop.installed():
        _signal_inside_a_c_callback(signal.SIGTERM)
    assert stop.requested and stop.signum == signal.SIGTERM


class _HalfBuilt:
    """An object whose construction a signal cut short: its finaliser meets a missing attribute
    (llvmlite's ObjectRef without ``_ptr``, seen once in a signalled sweep's start-up)."""

    def __del__(self):
        self._ptr.close()


def test_after_a_stop_a_finaliser_cut_short_is_not_printed(monkeypatch):
    said = []
    monkeypatch.setattr(sys, "unraisablehook", said.append)
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        _finaliser_after_a_stop(said)
    finally:  # a stopped block leaves both signals ignored (for its exit): not for the tests after
        for sig, h in handlers.items():
            signal.signal(sig, h)


def _finaliser_after_a_stop(said):
    stop = StopRequest()
    with stop.installed(ignore_after_stop=True):
        obj = _HalfBuilt()
        del obj  # no stop yet: reported
        stop.request(signal.SIGINT)
        obj = _HalfBuilt()
        del obj  # stopping: not
    assert [type(u.exc_value) for u in said] == [AttributeError]
    obj = _HalfBuilt()
    del obj  # collected after the block, on the way to exit 130: still not
    assert len(said) == 1
