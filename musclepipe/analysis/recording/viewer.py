"""Opening a recording in the Rerun viewer: the native viewer, or the web viewer on a machine
without a display, started as a process of the rerun-sdk's own CLI binary."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from musclepipe.analysis.recording.layout import RecordingError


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


def viewer_command(path: str | os.PathLike, *, web: bool = False) -> list[str]:
    """The command that opens ``path`` (see :func:`rerun_cli`)."""
    cmd = rerun_cli()
    if web:  # serves http://127.0.0.1:9090 (and gRPC on 9876), this machine only
        cmd += ["--web-viewer", "--bind", "127.0.0.1"]
    return cmd + [str(path)]


def view(path: str | os.PathLike, *, web: bool = False, wait: bool = True):
    """Open the Rerun viewer on a recording.

    Native viewer by default; ``web=True`` serves the web viewer on http://127.0.0.1:9090 instead
    (for a machine without a display; it runs until interrupted).  ``wait``: block until the viewer
    exits and return its exit status; otherwise return the :class:`subprocess.Popen`.  Raises
    :class:`RecordingError` (a ValueError) with one line if the file is missing, is not a
    recording, or there is no display for the native viewer.
    """
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"no recording at {str(path)!r}")
    if not path.is_file():
        raise RecordingError(f"{str(path)!r} is not a file")
    with open(path, "rb") as f:
        head = f.read(4)
    if not head.startswith(b"RRF"):  # the .rrd/.rbl file magic
        raise RecordingError(f"{str(path)!r} is not a Rerun recording (.rrd)")
    if not web and not _has_display():
        raise RecordingError(f"no display to open the viewer on (DISPLAY/WAYLAND_DISPLAY unset); "
                             f"use the web viewer, or copy {str(path)!r} to a machine with a display "
                             f"and run `rerun {path.name}`")
    try:
        proc = subprocess.Popen(viewer_command(path, web=web))
    except OSError as exc:
        raise RecordingError(f"cannot start the Rerun viewer: {exc.strerror or exc}") from None
    if not wait:
        return proc
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        return proc.wait()
