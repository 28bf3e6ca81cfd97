"""An ``OSError`` no command expected, as one line: a path component longer than the file
system allows (``ENAMETOOLONG``: 255 bytes on ext4, tmpfs, xfs) is bad input wherever it meets
the disk (``--data``, ``--out``, ``--rrd``, a config), so it is said once here, for every
command (:func:`musclepipe.cli.options.run_app`), naming the component and its length."""

from __future__ import annotations

import errno
import os


def _long_part(path: str, limit: int) -> str | None:
    for part in path.split(os.sep):
        if len(os.fsencode(part)) > limit:
            return part
    return None


def name_limit(path: str) -> int:
    """The longest name (bytes) the file system at ``path``'s nearest existing folder allows."""
    folder = os.path.dirname(os.path.abspath(path)) or os.sep
    while folder and not os.path.isdir(folder):
        folder = os.path.dirname(folder)
    try:
        return int(os.pathconf(folder or os.sep, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def unexpected_os_error_line(exc: OSError) -> str | None:
    """The ``error: ...`` line for ``exc`` when it is bad input (a name too long), else None."""
    if exc.errno != errno.ENAMETOOLONG:
        return None
    path = os.fsdecode(exc.filename) if exc.filename is not None else ""
    limit = name_limit(path) if path else 255
    part = _long_part(path, limit) if path else None
    if part is None:
        shown = repr(path[:80] + ("..." if len(path) > 80 else "")) if path else "a path"
        return f"error: {shown}: file name too long ({exc.strerror or exc})"
    return (f"error: the path component {part[:40]!r}... is {len(os.fsencode(part))} bytes, longer than the "
            f"{limit} bytes the file system allows: give a shorter name")


def check_names(path, option: str) -> None:
    """Refuse (InputError, one line) ``path`` before any work when one of its components is
    longer than the file system allows: for a command that writes it only at the end."""
    from musclepipe.errors import InputError

    text = os.fsdecode(path)
    limit = name_limit(text)
    part = _long_part(text, limit)
    if part is not None:
        raise InputError(f"{option}: the path component {part[:40]!r}... is {len(os.fsencode(part))} bytes, longer "
                         f"than the {limit} bytes the file system allows: give a shorter name")
