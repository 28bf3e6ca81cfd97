"""The configs shipped with musclepipe, and how a config argument names one.

The package data folder ``musclepipe/configs`` holds the TOML files of the repository's
``configs/`` (in a checkout it is a link to that folder, so there is one copy; the wheel holds
the files themselves).  A config argument that is an existing file is that file.  Otherwise a
shipped name (``thesis``, ``quick-release``, ``figures``, ``sensitivity-thesis``,
``identify-protocol``, ``example``, ...; with or without ``.toml``) is the package's copy, and
:func:`resolve` says so once per name on stderr: a pip user reaches the thesis's runs without a
checkout, and sees which file was read.  ``musclepipe configs`` lists them and
``musclepipe configs copy NAME [DIR]`` writes one out to edit.

May import: the standard library, :mod:`musclepipe.errors` and :mod:`.io` (both light: the CLI
imports this module to list the configs).
"""

from __future__ import annotations

import sys
from importlib import resources
from pathlib import Path

from musclepipe.errors import InputError

#: names already announced on stderr in this process (one line per name, not per read)
_SAID: set[str] = set()


def shipped_dir() -> Path:
    """The folder of the shipped configs inside the installed package."""
    return Path(str(resources.files("musclepipe") / "configs"))


def shipped_names() -> list[str]:
    """Every shipped config's name (its file name without ``.toml``), sorted."""
    folder = shipped_dir()
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


def shipped_path(name: str) -> Path | None:
    """The package's copy of the shipped config ``name`` (``thesis`` or ``thesis.toml``), or None."""
    stem = name[:-5] if name.endswith(".toml") else name
    if not stem or "/" in stem or "\\" in stem or stem.startswith("."):
        return None
    path = shipped_dir() / f"{stem}.toml"
    return path if path.is_file() else None


def resolve(arg: str | Path, *, quiet: bool = False) -> Path:
    """The file a config argument names: ``arg`` itself when it exists (or has a folder part, or
    is no shipped name), else the shipped copy, said on stderr once per name unless ``quiet``."""
    path = Path(arg)
    if path.exists() or len(path.parts) != 1:
        return path
    found = shipped_path(str(arg))
    if found is None:
        return path
    if not quiet and found.stem not in _SAID:
        _SAID.add(found.stem)
        print(f"config {found.stem}: the copy shipped with musclepipe, {found} "
              f"(`musclepipe configs copy {found.stem}` writes one to edit)", file=sys.stderr)
    return found


def not_found_hint(arg: str | Path) -> str:
    """What to add to "config file ... not found": the shipped name its file name matches, or the list."""
    stem = Path(arg).name.removesuffix(".toml")
    if shipped_path(stem) is not None:
        return f" (the shipped copy is `{stem}`: give that name, or `musclepipe configs copy {stem}`)"
    names = shipped_names()
    return f" (shipped configs: {', '.join(names)}; `musclepipe configs` lists them)" if names else ""


def copy_out(name: str, folder: str | Path = ".") -> Path:
    """Write the shipped config ``name`` to ``folder/NAME.toml`` (atomically), refusing to overwrite."""
    source = shipped_path(name)
    if source is None:
        raise InputError(f"no shipped config {name!r}: {', '.join(shipped_names())} (`musclepipe configs`)")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{str(folder)!r} is not a directory")
    dest = folder / source.name
    if dest.exists():
        raise InputError(f"{str(dest)!r} exists: remove it or give another folder")
    from musclepipe.pipeline.io import write_bytes_atomic

    write_bytes_atomic(dest, source.read_bytes())
    return dest
