"""The quick-release runs of Model 9 (§2.3, §4.3.9, §5.9; docs/spec.md §8), read from the dataset.

Protocols: ``thesis`` (loads 0.05..0.95 Fmax, release at 1 s from the 50 mm hold) and ``wide``
(:func:`wide_protocol`): the muscle held at the length that puts the CE at Lo during the hold, and
loads Fiso - b*u for nominal damper velocities u = +-0.05..0.5 m/s (assisting loads below zero
for fast shortening, loads above Fiso for lengthening), because with the thesis's loads the
parallel damper caps the filtered CE velocity at a few cm/s.

Every run comes from a :class:`~musclepipe.analysis.runs.RunSource` (``configs/quick-release.toml``
describes exactly these runs; ``musclepipe sweep`` it first).  The loads are computed here from
the runs' own saturation points, as before; the wide protocol's hold length is the one the config
sets (:func:`optimal_hold_length`).  Results are cached per source.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import pandas as pd

from musclepipe.analysis.runs import QUICK_RELEASE_CONFIG, RunSource, as_source
from musclepipe.errors import InputError
from musclepipe.model.parameters import resolve
from musclepipe.numerics.quantities import saturation_point

#: The configs whose runs the quick-release analysis reads.
QUICK_RELEASE_CONFIGS = (QUICK_RELEASE_CONFIG,)
MODEL = 9  # the quick-release model (§4.3.9)
THESIS_FREQUENCIES_HZ: tuple[int, ...] = (100, 80, 60, 40, 20)
#: Thesis protocol: loads as fractions of the saturation point (from small to just below it).
LOAD_FRACTIONS: tuple[float, ...] = (0.05, 0.2, 0.35, 0.5, 0.65, 0.8, 0.95)
#: Wide protocol: nominal damper velocities u (m/s); load = Fiso - pe_damping * u.
WIDE_U_M_S: tuple[float, ...] = (-0.5, -0.4, -0.3, -0.2, -0.1, -0.05, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
DURATION_S = 2.0  # 1 s hold at the release length, 1 s after the release


@dataclass(frozen=True)
class Release:
    """One quick-release run."""

    protocol: str  # "thesis" or "wide"
    frequency: int
    load: float  # ef (N)
    fmax: float  # saturation point of the hold (N)
    overrides: tuple[tuple[str, float], ...]
    frame: pd.DataFrame


def source(data=None) -> RunSource:
    """A RunSource over the data directory ``data`` (default ``data``) and
    ``configs/quick-release.toml``; a RunSource is returned as it is."""
    return as_source(data, QUICK_RELEASE_CONFIGS)


def _run(src: RunSource, frequency: int, load: float, overrides: tuple = (), duration: float = DURATION_S) -> pd.DataFrame:
    """One Model 9 run (overrides as a tuple of pairs)."""
    return src.frame(MODEL, frequency, load, duration=duration, overrides=overrides)


def fmax(src: RunSource, frequency: int, overrides: tuple = ()) -> float:
    """Saturation point of the hold (Table 5.5), from a Model 9 run (the hold is load-independent)."""
    return saturation_point(_run(src, frequency, 0.0, overrides))


@functools.lru_cache(maxsize=None)
def thesis_runs(src: RunSource, frequencies: tuple[int, ...] = THESIS_FREQUENCIES_HZ,
                fractions: tuple[float, ...] = LOAD_FRACTIONS) -> tuple[Release, ...]:
    """The thesis protocol: at every frequency, loads fraction * Fmax, Fmax computed."""
    out = []
    for f in frequencies:
        fm = fmax(src, f)
        for q in fractions:
            ef = round(q * fm, 6)
            out.append(Release("thesis", f, ef, fm, (), _run(src, f, ef)))
    return tuple(out)


def optimal_hold_length(src: RunSource, frequency: int) -> float:
    """ce_initial_length (m) at which the CE sits at Lo during the hold (ending point = Lo): the
    value the configs set on the Model 9 runs at ``frequency``.

    The classic experimental choice (hold the muscle at the length of maximal isometric force),
    found by Brent's method on the ending point of hold-only Model 9 runs to 1 um and rounded to
    1 nm when the config was written; ``tests/test_quickrelease.py`` finds it again.
    """
    values = src.parameter_values("ce_initial_length", MODEL, frequency)
    if len(values) != 1:
        names = ", ".join(str(c) for c in src.configs)
        raise InputError(f"the wide quick-release protocol needs one ce_initial_length for Model 9 at {frequency} Hz "
                         f"in {names}; found {len(values)}")
    return values[0]


@functools.lru_cache(maxsize=None)
def wide_protocol(src: RunSource, frequencies: tuple[int, ...] = THESIS_FREQUENCIES_HZ,
                  u_m_s: tuple[float, ...] = WIDE_U_M_S) -> tuple[Release, ...]:
    """Our protocol: CE at Lo during the hold, loads Fiso - b*u over +-u (see the module doc)."""
    b = resolve()["pe_damping"]
    out = []
    for f in frequencies:
        ov = (("ce_initial_length", round(optimal_hold_length(src, f), 9)),)
        fiso = fmax(src, f, ov)
        for u in u_m_s:
            ef = round(fiso - b * u, 6)
            out.append(Release("wide", f, ef, fiso, ov, _run(src, f, ef, ov)))
    return tuple(out)


def release_index(frame: pd.DataFrame) -> int:
    p = frame.attrs["musclepipe"]["parameters"]
    return int(round(p["release_time"] / p["filter_period"]))
