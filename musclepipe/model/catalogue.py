"""The nine thesis models as one declarative catalogue (§4.3.2, docs/spec.md §5).

A model is a set of parts (contractile element with optional fv/fl, spindle, reflex, hard stop)
plus the boundary condition of the muscle's right end.  Each model differs from the one it
builds on by a line.  Protocols (how the end is loaded and how the CE is stimulated) live in
:mod:`musclepipe.model.protocols`; the thesis's protocol for each model is its default.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace
from types import MappingProxyType

from musclepipe.errors import InputError


class End(enum.IntEnum):
    """Boundary condition of the right tendon (values are the kernel's codes)."""

    FIXED = 0  # Ground2 at 50 mm: isometric (Models 1, 5)
    FREE = 1  # Body3 pulled by the constant external force ef (Models 2-4, 6-8)
    HELD_THEN_FREE = 2  # Body3 held at 50 mm until release_time, then free (Model 9)


@dataclass(frozen=True)
class Model:
    number: int
    name: str
    end: End
    fv: bool = False
    fl: bool = False
    spindle: bool = False
    reflex: bool = False
    hard_stop: bool = False
    duration_s: float = 1.0  # the thesis's simulation time
    results: str = ""  # where the thesis shows it


_m1 = Model(1, "isometric contraction", End.FIXED, duration_s=1.0, results="Tables 5.1, 5.2; Figs 5.1-5.15")
_m2 = replace(_m1, number=2, name="force-velocity", end=End.FREE, fv=True, results="Figs 5.16-5.19")
_m3 = replace(_m1, number=3, name="force-length", end=End.FREE, fl=True, duration_s=2.0, results="Figs 5.20-5.21")
_m4 = replace(_m3, number=4, name="both relations", fv=True, results="Fig 5.22")
_m5 = replace(_m1, number=5, name="spindle, isometric", spindle=True, results="Tables 5.3, 5.4; Figs 5.23-5.26")
_m6 = replace(_m4, number=6, name="spindle, free", spindle=True, results="Fig 5.27")
_m7 = replace(_m6, number=7, name="stretch reflex", reflex=True, results="Figs 5.28-5.41")
_m8 = replace(_m7, number=8, name="hard stop on spindle SE", hard_stop=True, results="Figs 5.42-5.47")
_m9 = replace(_m4, number=9, name="quick release", end=End.HELD_THEN_FREE, results="Table 5.5; Figs 5.48-5.62")

MODELS = MappingProxyType({m.number: m for m in (_m1, _m2, _m3, _m4, _m5, _m6, _m7, _m8, _m9)})


def get_model(number: object) -> Model:
    try:
        if isinstance(number, bool):
            raise ValueError
        n = int(number.strip()) if isinstance(number, str) else int(number)  # type: ignore[arg-type]
        if not isinstance(number, str) and n != number:
            raise ValueError
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"model {number!r} is not one of 1-9") from None
    if n not in MODELS:
        raise InputError(f"model {number!r} is not one of 1-9")
    return MODELS[n]
