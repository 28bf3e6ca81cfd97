"""Locks on a data directory: one sweep at a time writes summaries into it.

Why a lock.  A sweep reads which runs are complete, then computes the others in chunks, each
chunk's rows going to one file named by its run ids.  Two sweeps that share runs and start
together both find those runs missing and both write them, in files of different names (their
chunks differ): two rows for one run, which every one-line reader (``pd.read_parquet``,
``pyarrow.dataset``, DuckDB, polars) counts twice.  So a sweep holds :data:`LOCK_NAME` in the
data directory, exclusively, from before it reads what is complete until its last file is
written; a second sweep waits for it (one line on stderr naming the holder), then finds the
shared runs complete and computes only the rest.  The cost is one ``open`` + ``flock`` per
sweep, nothing per run; what it gives up is running two sweeps into one directory at once
(each uses every core anyway; sweeps into different directories do not wait).

``flock`` locks are released by the kernel when the holder dies (kill -9 included), so a killed
sweep never leaves the directory locked.  A thread lock beside it keeps two threads of one
process apart too (on NFS, Linux turns ``flock`` into a POSIX lock, which is per process).
A directory where the lock cannot be created (read-only) is not locked: nothing can be
written there either.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import threading
import time
from pathlib import Path

#: the lock file, at the top of the data directory (a dot name: no reader lists it)
LOCK_NAME = ".sweep.lock"
#: seconds between two tries while another sweep holds the lock
POLL_S = 0.1

_threads: dict[str, threading.Lock] = {}
_threads_guard = threading.Lock()


def _thread_lock(path: Path) -> threading.Lock:
    with _threads_guard:
        return _threads.setdefault(str(path), threading.Lock())


class DatasetLock:
    """The held lock of one data directory (:func:`acquire`); ``release()`` gives it back."""

    def __init__(self, path: Path, fd: int, tlock: threading.Lock):
        self.path, self._fd, self._tlock = path, fd, tlock

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
        finally:
            os.close(self._fd)
            self._fd = None
            self._tlock.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def holder(path: Path) -> str:
    """Who holds the lock, as its holder wrote it: "pid N on HOST since T", or "another process"."""
    try:
        info = json.loads(Path(path).read_text() or "{}")
        return f"pid {info['pid']} on {info['host']} since {info['since']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "another process"


def acquire(data: str | os.PathLike, stop=None, notify=None, what: str = "sweep") -> DatasetLock | None:
    """Wait for and take the lock of ``data`` (created if needed).  ``notify(line)`` is called
    once if another process holds it.  Returns None when ``stop`` (a
    :class:`~musclepipe.pipeline.interrupts.StopRequest`) is requested while waiting, or when the
    lock cannot be created (a read-only directory: nothing will be written)."""
    path = Path(data) / LOCK_NAME
    try:
        Path(data).mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        return None
    tlock = _thread_lock(path.resolve())
    told = False
    try:
        while True:
            if tlock.acquire(timeout=POLL_S):
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    tlock.release()
            if not told and notify is not None:
                notify(f"{what}: waiting for the sweep that holds {path} ({holder(path)}) to finish")
                told = True
            if stop is not None and stop.requested:
                os.close(fd)
                return None
            time.sleep(POLL_S)
    except BaseException:
        os.close(fd)
        raise
    try:  # say who holds it, for a waiting sweep's line (the lock, not this text, excludes)
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                  "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}).encode(), 0)
    except OSError:
        pass
    return DatasetLock(path, fd, tlock)


__all__ = ["acquire", "DatasetLock", "LOCK_NAME", "holder"]
