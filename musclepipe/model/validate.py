"""Strict checks of user input, shared by the Python API and the CLI.

Every check returns the value in the form the simulator uses, or raises one
:class:`~musclepipe.errors.InputError` whose one line names the argument and says what it must be.
Strict means: a bool is a bool (``twitch='no'`` is refused, not taken as a true string), a number
is a real, finite number (``10**400`` is refused, not an ``OverflowError``), a mapping is a
mapping, and an enum accepts its members and their names in any case, with ``-`` or ``_``
(``'free'``, ``'FREE'``, ``'held-then-free'``, ``'held_then_free'``).  Numbers may come as
strings, because the CLI and the sweep configs pass them so (``--load 0.5``).
"""

from __future__ import annotations

import enum
import math
from typing import Mapping, TypeVar

from musclepipe.errors import InputError

E = TypeVar("E", bound=enum.Enum)


def _head(label: str, raw: object) -> str:
    text = repr(raw)
    if len(text) > 60:  # a 10**400 or a long string: the error stays one short line
        text = text[:57] + "..."
    return f"{label}{text}" if label.endswith("=") else f"{label} {text}"


def _is_numpy_bool(raw: object) -> bool:
    # by name: the model layer does not import numpy for this
    return type(raw).__module__ == "numpy" and type(raw).__name__ in ("bool", "bool_")


def check_bool(label: str, raw: object) -> bool:
    """A Python or numpy bool; anything else (``'no'``, ``1``, ``None``) is an InputError."""
    if isinstance(raw, bool):
        return raw
    if _is_numpy_bool(raw):
        return bool(raw)
    raise InputError(f"{_head(label, raw)} is not a bool (True or False)")


def check_real(label: str, raw: object, unit: str, *, positive: bool = False, nonnegative: bool = False,
               integer: bool = False, maximum: float | None = None, why_max: str = "") -> float:
    """A finite float from a real number or a numeric string, within the bounds given."""
    head = _head(label, raw)
    if isinstance(raw, (bool, complex)) or _is_numpy_bool(raw):
        raise InputError(f"{head} is not a number ({unit})")
    if getattr(raw, "ndim", 0) != 0:  # float() takes a one-element array; a scalar is meant
        raise InputError(f"{head} is not a single number ({unit})")
    try:
        value = float(raw)  # type: ignore[arg-type]
    except OverflowError:
        raise InputError(f"{head} is too large to be a number ({unit})") from None
    except (TypeError, ValueError):
        raise InputError(f"{head} is not a number ({unit})") from None
    if not math.isfinite(value):
        raise InputError(f"{head} must be a finite number ({unit})")
    if positive and value <= 0:
        raise InputError(f"{head} must be > 0 ({unit})")
    if nonnegative and value < 0:
        raise InputError(f"{head} must be >= 0 ({unit})")
    if integer and value != int(value):
        raise InputError(f"{head} must be a whole number")
    if maximum is not None and value > maximum:
        raise InputError(f"{head} exceeds the maximum {maximum:g} ({unit}){': ' + why_max if why_max else ''}")
    return value


def check_mapping(label: str, raw: object) -> dict[str, object]:
    """A mapping of names (str) to values; None is the empty mapping."""
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise InputError(f"{_head(label, raw)} is not a mapping of parameter names to values")
    for key in raw:
        if not isinstance(key, str):
            raise InputError(f"{label} key {_head('', key).strip()} is not a parameter name (a str)")
    return dict(raw)


def check_choice(label: str, raw: object, choices: type[E]) -> E:
    """A member of the enum ``choices``: a member, or its name in any case with '-' or '_'."""
    if isinstance(raw, choices):
        return raw
    if isinstance(raw, str):
        key = raw.strip().upper().replace("-", "_")
        if key in choices.__members__:
            return choices[key]
    names = ", ".join(m.name.lower().replace("_", "-") for m in choices)
    raise InputError(f"{_head(label, raw)} is not one of {names}")
