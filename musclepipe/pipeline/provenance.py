"""Provenance of a result: the one place that asks git and the package metadata (used in every
run file's metadata and in the report)."""

from __future__ import annotations

import platform
import subprocess
import sys
import threading
from importlib import metadata as importlib_metadata
from pathlib import Path

from musclepipe.pipeline.io import HOST


def _version(dist: str) -> str | None:
    try:
        return importlib_metadata.version(dist)
    except importlib_metadata.PackageNotFoundError:
        return None


def git_state() -> dict:
    """Commit of the checkout musclepipe is imported from, and whether its code differs from it:
    ``dirty`` is true when a tracked file is modified or an untracked file sits in the package
    (untracked data and reports elsewhere do not count).  ``changed`` lists up to 20 such paths.
    All None outside a git checkout."""
    root = Path(__file__).resolve().parents[2]
    none = {"commit": None, "dirty": None, "changed": None}

    def git(*args, timeout=30):
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=timeout)

    try:
        commit = git("rev-parse", "HEAD", timeout=10)
        if commit.returncode != 0:
            return none
        tracked = git("status", "--porcelain", "--untracked-files=no")
        package = git("status", "--porcelain", "--untracked-files=all", "--", "musclepipe")
        if tracked.returncode != 0 or package.returncode != 0:
            return {"commit": commit.stdout.strip(), "dirty": None, "changed": None}
        lines = sorted(set(tracked.stdout.splitlines()) | set(package.stdout.splitlines()))
        return {"commit": commit.stdout.strip(), "dirty": bool(lines), "changed": [ln[3:] for ln in lines[:20]]}
    except (OSError, subprocess.SubprocessError):
        return none


def provenance(executor: str | None = None) -> dict:
    """Where a result comes from: versions, platform, git state, command line, executor, host."""
    from musclepipe import __version__
    from musclepipe.numerics.version import SIMULATOR_VERSION

    pkgs = ("numpy", "numba", "llvmlite", "pandas", "pyarrow", "scipy", "dask", "distributed")
    return {
        "musclepipe": __version__,
        "simulator_version": SIMULATOR_VERSION,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": {p: v for p in pkgs if (v := _version(p))},
        "git": git_state(),
        "command": " ".join(sys.argv),
        "executor": executor,
        "submitted_from": HOST,
    }


def provenance_in_background():
    """:func:`provenance` made in a thread from now on (its git commands run while a sweep
    surveys its runs); the callable returned waits for it and returns it with
    ``executor`` still to be filled.  Call that before this process forks or starts workers:
    no thread of ours runs then."""
    made: dict = {}
    thread = threading.Thread(target=lambda: made.update(provenance()), daemon=True)
    thread.start()

    def wait() -> dict:
        thread.join()
        return made or provenance()  # an error in the thread: made here again, where it shows

    return wait
