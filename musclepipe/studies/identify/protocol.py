"""A quick-release protocol as an experimenter runs it (Model 9, §4.3.9): per trial, the length
the clamp holds, the load as a fraction of the isometric force measured in that trial's own hold,
and how long the record runs after the release; one release time for all trials.

The loads are fractions so that one protocol applies to any muscle: the experimenter reads the
isometric force off the hold (the actuator cancels the net force until the release) and sets the
load from it, as the thesis does with Fmax (0.05..0.95 of it).  :func:`to_config` writes a
protocol as a ``musclepipe sweep`` config for a given (nominal) muscle's isometric forces, and
:func:`from_config` reads one back (the fractions recovered from the thesis muscle's forces).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from musclepipe.errors import InputError

THESIS_CE_INITIAL_M = 0.04  # §4.3.1: the CE's initial length (the clamp at 50 mm total)
THESIS_FRACTIONS = (0.05, 0.2, 0.35, 0.5, 0.65, 0.8, 0.95)  # §4.3.9 / Table 5.5's loads, of Fmax
THESIS_POST_S = 0.2  # what identify fits of the thesis protocol: 1.2 s records, released at 1 s


@dataclass(frozen=True)
class TrialDesign:
    load_fraction: float  # of the isometric force measured in this trial's hold
    ce_initial_m: float = THESIS_CE_INITIAL_M  # the clamp: ce_initial_length (total = this + 2 SE rest lengths)
    post_s: float = THESIS_POST_S  # record length after the release (s)


@dataclass(frozen=True)
class Protocol:
    name: str
    trials: tuple[TrialDesign, ...]
    release_s: float = 1.0
    frequency: int = 100

    @property
    def holds(self) -> tuple[float, ...]:
        """The distinct clamp settings, in order of first use."""
        return tuple(dict.fromkeys(t.ce_initial_m for t in self.trials))

    @property
    def end_s(self) -> float:
        return self.release_s + max(t.post_s for t in self.trials)


def thesis_protocol(frequency: int = 100) -> Protocol:
    """§4.3.9: held at 50 mm, released at 1 s, seven loads 0.05..0.95 Fmax, 0.2 s records."""
    return Protocol("thesis", tuple(TrialDesign(q) for q in THESIS_FRACTIONS), 1.0, frequency)


def to_config(protocol: Protocol, fiso_by_hold: dict[float, float], header: str) -> str:
    """The protocol as a sweep config (TOML text): one grid per (clamp, record length), loads in N
    from ``fiso_by_hold`` (the isometric force at each clamp setting, N), ``header`` as comments."""
    groups: dict[tuple[float, float], list[float]] = {}
    for t in protocol.trials:
        groups.setdefault((t.ce_initial_m, t.post_s), []).append(round(t.load_fraction * fiso_by_hold[t.ce_initial_m], 6))
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += ["[sweep]", f'name = "{protocol.name}"',
              'description = "Model 9 quick release designed for fv identification (docs/identify.md)"',
              "models = 9", f"frequencies = {protocol.frequency}", f"release_time = {protocol.release_s!r}", ""]
    for (ce, post), loads in groups.items():
        lines += ["[[sweep.grid]]",
                  f'label = "clamp: CE initial {ce * 1e3:.4f} mm, Fiso {fiso_by_hold[ce]:.6g} N, record to {post:g} s '
                  f'after the release"',
                  f"duration = {round(protocol.release_s + post, 6)!r}",
                  f"set = {{ce_initial_length = {round(ce, 9)!r}}}",
                  f"loads = [{', '.join(repr(q) for q in loads)}]", ""]
    return "\n".join(lines)


def from_config(path: str | Path, isometric) -> Protocol:
    """The protocol a config written by :func:`to_config` describes; ``isometric(ce_initial_m,
    release_s)`` gives the isometric force (N) the config's loads were computed from (one
    InputError line for a config that is not a one-frequency Model 9 protocol)."""
    from musclepipe.pipeline import expand, load_config

    runs = expand(load_config(path))
    where = str(path)
    if not runs or {r.model for r in runs} != {9} or len({r.frequency for r in runs}) != 1:
        raise InputError(f"{where}: a protocol config holds Model 9 runs at one frequency")
    releases = {dict(r.overrides).get("release_time", 1.0) for r in runs}
    if len(releases) != 1:
        raise InputError(f"{where}: a protocol has one release time, found {sorted(releases)}")
    release = float(releases.pop())
    fiso: dict[float, float] = {}
    trials = []
    for r in runs:
        ce = float(dict(r.overrides).get("ce_initial_length", THESIS_CE_INITIAL_M))
        if ce not in fiso:
            fiso[ce] = float(isometric(ce, release))
        trials.append(TrialDesign(r.load / fiso[ce], ce, round(r.duration - release, 9)))
    return Protocol(Path(path).stem, tuple(trials), release, runs[0].frequency)
