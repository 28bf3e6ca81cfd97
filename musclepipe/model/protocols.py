"""Protocols: how the muscle's end is loaded and how the CE is stimulated (separate from physics).

The thesis's protocol for each model is the default: its end condition from the catalogue and a
tetanic stimulus train.  §4.3.2.1 (stimulus train), §4.3.9 (quick release), Figs 5.7-5.10
(single twitch), §4.3.2.7 / SPEC §7 (how the reflex changes the stimulus frequency).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from musclepipe.model.catalogue import End, Model


class Stimulation(enum.IntEnum):
    TETANUS = 0  # a stimulus at every rising zero crossing of the (possibly reflex-shifted) sine
    SINGLE_TWITCH = 1  # one stimulus at t = 0 only (Figs 5.7-5.10)


class ReflexPhase(enum.IntEnum):
    """How f + Ia drives the stimulus sine in Models 7-8 (SPEC §7)."""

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
