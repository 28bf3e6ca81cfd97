"""Where a sweep's chunks run: every backend is a ``concurrent.futures.Executor``.

* ``InlineExecutor``: in this process, one chunk at a time (``--jobs 1``);
* ``ProcessPoolExecutor``: a local pool (``--jobs N``), forked after the kernels are loaded so
  workers start warm; workers ignore Ctrl-C / SIGTERM (the parent stops the pool cleanly) and
  get SIGKILL when the parent dies (Linux ``PR_SET_PDEATHSIG``);
* ``distributed.Client.get_executor()``: Dask, on an existing cluster (``--scheduler``) or a
  loopback ``LocalCluster`` (``--dask-local N``).  Workers write the files themselves, so the data
  directory must be visible to every worker at the same absolute path.

:class:`Backend` pairs the executor with its name, its number of workers and how to close
whatever it started; the sweep loop (:mod:`.execute`) sees only ``submit``, futures and
``shutdown``.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import signal
import sys
import threading
from dataclasses import dataclass, field
from typing import Callable

from musclepipe.errors import InputError


class InlineExecutor(cf.Executor):
    """Runs each call when it is submitted, in this thread: a done future comes back.  Ctrl-C
    (KeyboardInterrupt) is not caught: it stops the sweep loop, as on the other executors."""

    def submit(self, fn, /, *args, **kwargs):
        f: cf.Future = cf.Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 - delivered through the future, as a pool does
            f.set_exception(exc)
        return f


@dataclass
class Backend:
    executor: cf.Executor
    name: str
    workers: int
    #: chunks in flight at once: enough to keep every worker busy, few enough that an
    #: interrupt has little to cancel
    window: int
    closers: list[Callable[[], None]] = field(default_factory=list)
    #: how to shut the executor down: a local pool lets running chunks finish and drops queued
    #: ones; Dask cancels what is left (a cancelled task's files are whole or absent anyway)
    shutdown: dict = field(default_factory=lambda: {"wait": True, "cancel_futures": True})
    #: stops what still runs, at once (after an interrupt's grace): a local pool's workers
    #: are killed; None: nothing to kill (in-process, or Dask, which cancels on close)
    killer: Callable[[], None] | None = None
    #: chunks run in this thread (a signal may cut one short)
    in_process: bool = False
    #: why the executor can run nothing more (a lost Dask scheduler), or None while it can;
    #: the sweep loop asks between waits, since such an executor's futures never complete
    lost: Callable[[], str | None] | None = None

    def kill(self) -> None:
        if self.killer is not None:
            self.killer()

    def close(self) -> None:
        """Shut the executor down and close what it started.  A Dask client whose scheduler is
        gone, or going (reconnecting), raises from each of these (ClosedClientError,
        CommClosedError, a timeout): there is nothing left to stop then, and the sweep says
        what happened in its own line, so that is not raised."""
        for close in [lambda: self.executor.shutdown(**self.shutdown), *self.closers]:
            try:
                close()
            except Exception:  # noqa: BLE001 - see above
                if self.lost is None:
                    raise


def inline() -> Backend:
    return Backend(InlineExecutor(), "in-process", 1, 1, in_process=True)


def _worker_init() -> None:
    # the parent handles Ctrl-C and SIGTERM (also when sent to the whole process group) and
    # stops the pool cleanly; if the parent dies, PR_SET_PDEATHSIG below kills us
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def process_pool(workers: int) -> Backend:
    ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    others = set(multiprocessing.active_children())
    ex = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)

    def kill() -> None:
        """SIGKILL the pool's workers (they ignore SIGINT and SIGTERM) and reap them; the pool
        then sees them die, fails what they ran and shuts down without waiting on a queue."""
        mine = [p for p in multiprocessing.active_children() if p not in others]
        for p in mine:
            p.kill()
        for p in mine:
            p.join(5)

    return Backend(ex, f"process pool ({workers} workers)", workers, 2 * workers, killer=kill)


#: the transports a ``--scheduler`` address may name: those a scheduler in another process
#: listens on (``inproc://`` reaches only a scheduler inside this process, where there is none)
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss")


def scheduler_address(address: str) -> tuple[str, int]:
    """(host, port) of a ``--scheduler`` address, or a one-line :class:`InputError` (a port out
    of range, an unclosed ``[``, another transport: ``urllib`` raises ``ValueError`` for the
    first two and ``distributed`` for the third)."""
    from urllib.parse import urlsplit

    example = "an address like tcp://127.0.0.1:8786"
    try:
        u = urlsplit(address)
        host, port = u.hostname, u.port
    except ValueError as exc:  # "Port out of range 0-65535", "Invalid IPv6 URL"
        raise InputError(f"--scheduler {address!r} is not {example}: {exc}") from None
    if u.scheme not in SCHEDULER_SCHEMES:
        raise InputError(f"--scheduler {address!r}: the transport must be one of "
                         f"{', '.join(s + '://' for s in SCHEDULER_SCHEMES)} ({example})")
    if not host or not port:
        raise InputError(f"--scheduler {address!r} is not {example} (it needs a host and a port)")
    return host, port


def _probe(address: str) -> None:
    """Fail fast (one line) when the address is malformed or nothing listens there."""
    import socket

    host, port = scheduler_address(address)
    try:
        socket.create_connection((host, port), timeout=10).close()
    except OSError as exc:
        raise InputError(f"cannot connect to the Dask scheduler {address}: {exc.strerror or exc}") from None


def in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def dask(scheduler: str | None = None, local_workers: int | None = None, cluster=None) -> Backend:
    """A Dask client's executor: on ``cluster`` (an object, e.g. a LocalCluster the caller owns),
    at ``scheduler`` (an address), or on a new loopback LocalCluster of ``local_workers``."""
    if cluster is None and scheduler is not None:
        _probe(scheduler)  # a malformed address or no scheduler: one line, before distributed loads
    try:
        import logging

        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("Dask needs dask[distributed]: pip install 'dask[distributed]>=2024.1'") from None
    closers: list = []
    if cluster is not None:
        client = Client(cluster)
    elif scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:  # ValueError: an address distributed refuses
            raise InputError(f"cannot connect to the Dask scheduler {scheduler}: {exc}") from None
    else:
        # workers started while SIGINT is ignored keep ignoring it (CPython installs its
        # KeyboardInterrupt handler only when SIGINT is not ignored at start): Ctrl-C reaches
        # only this process, which then cancels the tasks and closes the cluster cleanly
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if in_main_thread() else None
        try:
            own = LocalCluster(n_workers=local_workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None, silence_logs=logging.ERROR)
        finally:
            if old is not None:
                signal.signal(signal.SIGINT, old)
        closers.append(own.close)
        client = Client(own)
    closers.insert(0, client.close)
    try:
        client.wait_for_workers(1, timeout=60)
    except (OSError, TimeoutError) as exc:
        for close in closers:
            close()
        raise InputError(f"no Dask workers at {client.scheduler.address}: {exc}") from None
    n = len(client.nthreads())
    workers = max(1, n)
    address = client.scheduler.address
    # the client's own "Failed to reconnect to scheduler ..., closing client": the sweep says
    # it in one line of its own (lost_scheduler) and ends
    logging.getLogger("distributed.client").setLevel(logging.CRITICAL)
    # ... and the tracebacks of connections cut off with it (CommClosedError from the IO loop's
    # callbacks, the batched comm, ...): the same loss, said in that line
    _quiet_closed_comms()
    return Backend(client.get_executor(pure=False), f"dask {address} ({n} workers)",
                   workers, 2 * workers, closers, {"wait": False}, lost=lambda: lost_scheduler(client, address))


class _ClosedComms:
    """A logging filter that drops records of a closed connection to the scheduler (an error
    whose chain holds distributed's ``CommClosedError`` or tornado's ``StreamClosedError``)."""

    NAMES = ("CommClosedError", "StreamClosedError")

    def filter(self, record) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        seen = 0
        while exc is not None and seen < 16:
            if type(exc).__name__ in self.NAMES:
                return False
            exc, seen = exc.__cause__ or exc.__context__, seen + 1
        return not any(name in record.getMessage() for name in self.NAMES)


def _quiet_closed_comms() -> None:
    """:class:`_ClosedComms` on the loggers distributed and tornado write through, and on the
    handlers distributed configures (a handler's filter sees the records its children pass up;
    a logger's only its own)."""
    import logging

    for name in ("distributed", "tornado", "tornado.application", "tornado.general"):
        log = logging.getLogger(name)
        for target in (log, *log.handlers):
            if not any(isinstance(f, _ClosedComms) for f in target.filters):
                target.addFilter(_ClosedComms())


def lost_scheduler(client, address: str) -> str | None:
    """A line when ``client`` has lost its scheduler for good: Dask tries to reconnect for the
    client's timeout (10 s for ``--scheduler``), then closes it; its futures never complete."""
    if client.status in ("closing", "closed"):
        return f"lost the Dask scheduler {address}"
    return None
