"""Opening a recording in the Rerun viewer: the native viewer, or the web viewer on a machine
without a display, started as a process of the rerun-sdk's own CLI binary.

The web viewer is two servers of that one process: the viewer's page over HTTP (``port``,
default 9090) and the gRPC server holding the recording (``grpc_port``, default 9876).  The
page's bare address opens rerun's welcome screen; what loads the data is the page with
``?url=rerun+http://HOST:GRPC_PORT/proxy`` (:func:`viewer_url`), which :func:`view` hands to
``announce`` once both ports answer.  While it serves, SIGINT and SIGTERM sent to this process are
forwarded to the viewer (so stopping ``musclepipe view`` stops the servers, no port is left
behind), and a port that something else listens on is a one-line error before anything starts.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
from pathlib import Path
from typing import Callable

from musclepipe.analysis.recording.layout import RecordingError

HOST = "127.0.0.1"
WEB_PORT = 9090
GRPC_PORT = 9876
#: Seconds to wait for the viewer's ports to answer, and for it to stop after a forwarded signal.
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 10.0


def _has_display() -> bool:
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        return any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"))
    return True


def rerun_cli() -> list[str]:
    """The rerun CLI of this interpreter's rerun-sdk: its binary itself (so that terminating the
    process we start stops the viewer; ``python -m rerun_cli`` would leave it running), found as
    ``rerun_cli/__main__.py`` finds it, or ``python -m rerun_cli`` where that fails."""
    try:
        import rerun_cli as pkg
    except ImportError:
        raise RecordingError("the Rerun viewer is not installed (pip install rerun-sdk)") from None
    here = os.path.dirname(pkg.__file__)
    if os.environ.get("RERUN_CLI_PATH"):
        exe = os.environ["RERUN_CLI_PATH"]
    elif sys.platform == "darwin" and os.path.exists(os.path.join(here, "Rerun.app", "Contents", "MacOS", "Rerun")):
        exe = os.path.join(here, "Rerun.app", "Contents", "MacOS", "Rerun")
    else:
        exe = os.path.join(here, "rerun")
    if sys.platform.startswith("win") and not exe.endswith(".exe"):
        exe += ".exe"
    return [exe] if os.path.isfile(exe) else [sys.executable, "-m", "rerun_cli"]


def viewer_url(port: int = WEB_PORT, grpc_port: int = GRPC_PORT, host: str = HOST) -> str:
    """The web viewer's address that loads the recording its gRPC server holds."""
    proxy = f"rerun+http://{host}:{grpc_port}/proxy"
    return f"http://{host}:{port}/?url={urllib.parse.quote(proxy, safe='')}"


def viewer_command(path: str | os.PathLike, *, web: bool = False, port: int = WEB_PORT,
                   grpc_port: int = GRPC_PORT) -> list[str]:
    """The command that opens ``path`` (see :func:`rerun_cli`)."""
    cmd = rerun_cli()
    if web:  # this machine only
        cmd += ["--web-viewer", "--bind", HOST, "--web-viewer-port", str(port), "--port", str(grpc_port)]
    return cmd + [str(path)]


def check_port(port: int, what: str) -> None:
    """Raise a one-line :class:`RecordingError` if something listens on ``HOST:port``."""
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise RecordingError(f"{what} port {port!r} is not a port number (1-65535)")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a closed viewer's TIME_WAIT is no conflict
        try:
            s.bind((HOST, port))
        except OSError as exc:
            flag = "--port" if what == "web viewer" else "--grpc-port"
            raise RecordingError(f"port {port} ({what}) on {HOST} is in use: {exc.strerror or exc}; "
                                 f"stop what serves it or choose another with {flag} N") from None


def port_answers(port: int, host: str = HOST, timeout: float = 0.5) -> bool:
    """Whether something accepts TCP connections on ``host:port`` (within ``timeout`` seconds)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(timeout)
        return s.connect_ex((host, port)) == 0


def free_port(host: str = HOST) -> int:
    """A port nothing listens on now (the OS's pick; free until something else takes it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _check_file(path: Path) -> None:
    if not path.exists():
        raise RecordingError(f"no recording at {str(path)!r}")
    if not path.is_file():
        raise RecordingError(f"{str(path)!r} is not a file")
    with open(path, "rb") as f:
        head = f.read(4)
    if not head.startswith(b"RRF"):  # the .rrd/.rbl file magic
        raise RecordingError(f"{str(path)!r} is not a Rerun recording (.rrd)")


#: seconds ``rerun rrd verify`` may take (a thesis sweep's 83 MB recording: well under this)
VERIFY_TIMEOUT_S = 120.0


def verify_recording(path: Path) -> None:
    """Refuse (RecordingError, one line saying what is wrong) a recording that does not read
    whole: ``rerun rrd verify`` decodes every message and checks the footer that
    ``RecordingStream.save`` writes last, so a truncated file (a copy cut short, a full disk) is
    found before it is served; the viewer would show what survived without a word."""
    try:
        done = subprocess.run([*rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True,
                              timeout=VERIFY_TIMEOUT_S, env={**os.environ, "CI": "1"}, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired:
        raise RecordingError(f"{str(path)!r}: `rerun rrd verify` did not finish within {VERIFY_TIMEOUT_S:g} s") from None
    except OSError as exc:
        raise RecordingError(f"cannot run `rerun rrd verify` on {str(path)!r}: {exc.strerror or exc}") from None
    if done.returncode != 0:
        said = [ln.strip() for ln in (done.stderr + done.stdout).splitlines() if ln.strip()]
        why = next((ln for ln in said if ln.startswith('"')), said[0] if said else f"exit {done.returncode}")
        why = why.split(": ", 1)[1] if why.startswith('"') and ": " in why else why
        size = path.stat().st_size
        raise RecordingError(f"{str(path)!r} is not a whole recording ({size:,} bytes): {why}; "
                             "write it again (musclepipe run/sweep --rrd)")


def _exit_status(code: int) -> int:
    """A child killed by signal N exits as a shell reports it, 128 + N."""
    return 128 - code if code < 0 else code


def serve(proc: subprocess.Popen, ready: Callable[[], bool] | None = None,
          announce: Callable[[], None] | None = None) -> int:
    """Wait for the viewer ``proc`` to exit and return its exit status, forwarding SIGINT and
    SIGTERM to it meanwhile (killing it if it has not stopped :data:`STOP_TIMEOUT_S` after one);
    ``announce`` is called once ``ready()`` is true.  On any other way out (an exception), the
    viewer is stopped too."""
    stop_by: list[float] = []

    def forward(signum, _frame):
        stop_by.append(time.monotonic() + STOP_TIMEOUT_S)
        try:
            proc.send_signal(signum)
        except ProcessLookupError:
            pass

    main = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)} if main else {}
    started = time.monotonic()
    try:
        pending = ready is not None
        while True:
            try:
                return _exit_status(proc.wait(timeout=0.2))
            except subprocess.TimeoutExpired:
                pass
            if stop_by and time.monotonic() > stop_by[0]:
                proc.kill()
            if pending and not stop_by and ready():
                pending = False
                if announce is not None:
                    announce()
            elif pending and time.monotonic() - started > START_TIMEOUT_S:
                raise RecordingError(f"the Rerun viewer did not start serving within {START_TIMEOUT_S:g} s")
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def view(path: str | os.PathLike, *, web: bool = False, wait: bool = True, port: int = WEB_PORT,
         grpc_port: int = GRPC_PORT, announce: Callable[[str], None] | None = None):
    """Open the Rerun viewer on a recording.

    Native viewer by default; ``web=True`` serves the web viewer on ``HOST:port`` and the recording
    on ``HOST:grpc_port`` instead (for a machine without a display; it runs until interrupted) and,
    once both answer, calls ``announce`` with :func:`viewer_url`, the link that opens on the data.
    ``wait``: block until the viewer exits and return its exit status (SIGINT/SIGTERM forwarded to
    it: :func:`serve`); otherwise return the :class:`subprocess.Popen`.  Raises
    :class:`RecordingError` (a ValueError) with one line if the file is missing, is not a
    recording or not a whole one (:func:`verify_recording`), a port is in use, or there is no
    display for the native viewer.
    """
    path = Path(path)
    _check_file(path)
    verify_recording(path)  # a truncated or damaged file is said, not served
    if web:
        check_port(port, "web viewer")
        check_port(grpc_port, "gRPC")
        if port == grpc_port:
            raise RecordingError(f"the web viewer and gRPC ports are both {port}; give them different ports")
    elif not _has_display():
        raise RecordingError(f"no display to open the viewer on (DISPLAY/WAYLAND_DISPLAY unset); "
                             f"use the web viewer (--web), or copy {str(path)!r} to a machine with a display "
                             f"and run `rerun {path.name}`")
    try:
        proc = subprocess.Popen(viewer_command(path, web=web, port=port, grpc_port=grpc_port))
    except OSError as exc:
        raise RecordingError(f"cannot start the Rerun viewer: {exc.strerror or exc}") from None
    if not wait:
        return proc
    if not web:
        return serve(proc)
    url = viewer_url(port, grpc_port)
    return serve(proc, lambda: port_answers(port) and port_answers(grpc_port),
                 None if announce is None else lambda: announce(url))
