"""Protocols: how the muscle's end is loaded and how the CE is stimulated (separate from physics).

The thesis's protocol for each model is the default: its end condition from the catalogue and a
tetanic stimulus train.  §4.3.2.1 (stimulus train), §4.3.9 (quick release), Figs 5.7-5.10
(single twitch), §4.3.2.7 / docs/spec.md §7 (how the reflex changes the stimulus frequency).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Mapping

from musclepipe.errors import InputError
from musclepipe.model.catalogue import End, Model
from musclepipe.model.validate import check_real


class Stimulation(enum.IntEnum):
    TETANUS = 0  # a stimulus at every rising zero crossing of the (possibly reflex-shifted) sine
    SINGLE_TWITCH = 1  # one stimulus at t = 0 only (Figs 5.7-5.10)


class ReflexPhase(enum.IntEnum):
    """How f + Ia drives the stimulus sine in Models 7-8 (docs/spec.md §7)."""

    PRODUCT = 0  # thesis: sin(2*pi*(f + Ia)*t); a changing frequency times t (spurious stimuli)
    INTEGRATED = 1  # sin(2*pi*integral (f + Ia) dt): a true instantaneous frequency


@dataclass(frozen=True)
class Protocol:
    end: End
    stimulation: Stimulation = Stimulation.TETANUS
    reflex_phase: ReflexPhase = ReflexPhase.PRODUCT

    @property
    def name(self) -> str:
        parts = [self.end.name.lower().replace("_", "-")]
        if self.stimulation is Stimulation.SINGLE_TWITCH:
            parts.append("single-twitch")
        if self.reflex_phase is ReflexPhase.INTEGRATED:
            parts.append("integrated-phase")
        return "+".join(parts)


def default_protocol(model: Model) -> Protocol:
    return Protocol(end=model.end)


#: Most nodes an excitation may have (each is two numbers of every lane's table in the kernel).
MAX_EXCITATION_NODES = 10_000


@dataclass(frozen=True)
class Excitation:
    """The neural excitation u(t) in [0, 1] that drives the activation state in place of the
    thesis's twitch train (:mod:`musclepipe.numerics.kernel`, ``docs/extending.md``): piecewise
    linear through (times[i], levels[i]), held at the first level before the first time and at
    the last after the last.  Equal consecutive times are a step.  A constant is one node.  The
    kernel samples u at every sample hit and holds it over the interval, as it holds fv and the
    Ia rate (§4.3.2.2)."""

    times: tuple[float, ...]
    levels: tuple[float, ...]

    def __post_init__(self) -> None:
        for name in ("times", "levels"):
            raw = getattr(self, name)
            if isinstance(raw, (str, bytes, Mapping)) or not hasattr(raw, "__iter__"):
                raise InputError(f"excitation {name} {raw!r} is not a list of numbers")
        times = tuple(check_real(f"excitation times[{i}]", t, "s", nonnegative=True) for i, t in enumerate(self.times))
        levels = tuple(check_real(f"excitation levels[{i}]", u, "0-1", nonnegative=True, maximum=1.0,
                                  why_max="an excitation is a fraction of full excitation")
                       for i, u in enumerate(self.levels))
        if not times or len(times) != len(levels):
            raise InputError(f"excitation has {len(times)} times and {len(levels)} levels: "
                             "it needs as many of each, at least one")
        if len(times) > MAX_EXCITATION_NODES:
            raise InputError(f"excitation has {len(times)} nodes, more than {MAX_EXCITATION_NODES}")
        for i in range(1, len(times)):
            if times[i] < times[i - 1] or (i > 1 and times[i] == times[i - 2]):
                raise InputError(f"excitation times[{i}] {times[i]!r} s: times must increase "
                                 "(two equal times are a step, three are not allowed)")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "levels", levels)

    def metadata(self) -> dict:
        """What a frame records (``attrs["musclepipe"]["excitation"]``)."""
        return {"times": list(self.times), "levels": list(self.levels)}

    def at(self, t: float) -> float:
        """u(t) (plain Python: the reference solver's and the tests'; the kernel evaluates the same)."""
        times, levels = self.times, self.levels
        if t < times[0]:
            return levels[0]
        i = 0
        while i + 1 < len(times) and t >= times[i + 1]:
            i += 1
        if i + 1 == len(times):
            return levels[-1]
        return levels[i] + (t - times[i]) * (levels[i + 1] - levels[i]) / (times[i + 1] - times[i])


def as_excitation(raw: object) -> Excitation | None:
    """None, an :class:`Excitation`, a number (a constant level) or a mapping
    ``{"times": [...], "levels": [...]}`` (a sweep config's ``excitation`` key)."""
    if raw is None or isinstance(raw, Excitation):
        return raw
    if isinstance(raw, Mapping):
        keys = set(raw)
        if keys != {"times", "levels"}:
            raise InputError(f"excitation {dict(raw)!r} needs exactly the keys times and levels, "
                             f"not {', '.join(sorted(map(str, keys))) or 'none'}")
        return Excitation(raw["times"], raw["levels"])
    level = check_real("excitation", raw, "0-1", nonnegative=True, maximum=1.0,
                       why_max="an excitation is a fraction of full excitation")
    return Excitation((0.0,), (level,))
