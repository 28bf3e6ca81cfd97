"""Quick-release trials as an experimenter records them: time, total length and tendon force.

A trial is one Model 9 run (§4.3.9, docs/spec.md §8) as measured: the muscle held at a length, stimulated
from t = 0 at ``frequency_hz``, released at ``release_time_s`` against the constant load
``load_N``; the samples are the total length (Body3's position, mm) and the force of the tendon
transducer at the muscle's end (the right SE's tension, N) at any rate >= 1 kHz, on any time
stamps (samples before t = 0 are pre-stimulus rest).  The estimator is given these arrays and
the per-trial protocol, nothing from the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from musclepipe.errors import InputError
from musclepipe.studies.identify.rigfile import COLUMNS, rig_frame
PER_TRIAL = ("frequency_hz", "load_N", "release_time_s")
MIN_RATE_HZ = 1000.0  # the floor: the post-release oscillation (44 ms) needs it


@dataclass(frozen=True)
class Trial:
    """One trial's protocol and samples (SI-free units of the file: s, mm, N)."""

    name: str
    frequency_hz: int
    load_N: float
    release_time_s: float
    time_s: np.ndarray
    length_mm: np.ndarray
    force_N: np.ndarray

    @property
    def hold_length_mm(self) -> float:
        """The held total length: the median length before the release (the clamp's setting)."""
        held = self.length_mm[self.time_s < self.release_time_s]
        return float(np.median(held))

    @property
    def rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.time_s)))


def _where(source: str, trial: object) -> str:
    return f"{source}: trial {trial!r}"


def check_trial(t: Trial, source: str = "trials") -> Trial:
    """The trial, or a one-line InputError naming what is wrong with it."""
    at = _where(source, t.name)
    for label, a in (("time_s", t.time_s), ("total_length_mm", t.length_mm), ("force_N", t.force_N)):
        if not np.all(np.isfinite(a)):
            raise InputError(f"{at}: {label} has NaN or infinite values")
    for label, v in (("load_N", t.load_N), ("release_time_s", t.release_time_s)):
        if not math.isfinite(v):
            raise InputError(f"{at}: {label} {v!r} is not a finite number")
    if t.time_s.size < 10:
        raise InputError(f"{at}: {t.time_s.size} samples; a trial needs at least 10")
    if not np.all(np.diff(t.time_s) > 0):
        i = int(np.argmax(~(np.diff(t.time_s) > 0)))
        raise InputError(f"{at}: time_s is not strictly increasing (sample {i + 1}: {t.time_s[i + 1]!r} "
                         f"after {t.time_s[i]!r})")
    if t.rate_hz < MIN_RATE_HZ * (1 - 1e-6):
        raise InputError(f"{at}: sampled at {t.rate_hz:.4g} Hz; identify needs >= {MIN_RATE_HZ:g} Hz")
    if not (t.release_time_s > max(0.0, t.time_s[0]) and np.sum(t.time_s > t.release_time_s) >= 10):
        raise InputError(f"{at}: no release in the trial (release_time_s {t.release_time_s!r} s, samples "
                         f"{t.time_s[0]:g}..{t.time_s[-1]:g} s; at least 10 samples after the release are needed)")
    if np.sum((t.time_s >= 0) & (t.time_s < t.release_time_s)) < 10:
        raise InputError(f"{at}: fewer than 10 samples during the hold (0 <= time_s < release_time_s)")
    return t


def check_trials(trials: list[Trial], source: str = "trials") -> list[Trial]:
    """At least two trials, each valid, all at one frequency."""
    if len(trials) < 2:
        raise InputError(f"{source}: {len(trials)} trial(s); identify needs at least two (different loads)")
    for t in trials:
        check_trial(t, source)
    freqs = sorted({t.frequency_hz for t in trials})
    if len(freqs) > 1:
        raise InputError(f"{source}: trials at {', '.join(map(str, freqs))} Hz; identify one frequency at a time "
                         "(each has its own fv table and activation)")
    return trials


def _frequency(source: str, name: object, raw: float) -> int:
    if not (math.isfinite(raw) and raw == int(raw) and raw > 0):
        raise InputError(f"{_where(source, name)}: frequency_hz {raw!r} is not a whole number of Hz")
    return int(raw)


def from_frame(df: pd.DataFrame, source: str = "trials") -> list[Trial]:
    """Trials from a table with :data:`COLUMNS` (one row per sample), in order of first appearance."""
    missing = [c for c in COLUMNS if c not in df.columns]
    if missing:
        raise InputError(f"{source}: missing column(s) {', '.join(missing)}; needs {', '.join(COLUMNS)}")
    numeric = {}
    for c in COLUMNS[1:]:
        v = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float)
        if not np.all(np.isfinite(v)):
            bad = int(np.argmax(~np.isfinite(v)))
            raise InputError(f"{source}: column {c} has a NaN or non-number value (row {bad + 1}: {df[c].iloc[bad]!r})")
        numeric[c] = v
    if df["trial"].isna().any():
        raise InputError(f"{source}: column trial has empty values")
    trials = []
    for name, idx in df.groupby("trial", sort=False).indices.items():
        for c in PER_TRIAL:
            vals = np.unique(numeric[c][idx])
            if vals.size != 1:
                raise InputError(f"{_where(source, name)}: {c} is not constant within the trial ({vals[:3].tolist()} ...)")
        trials.append(Trial(str(name), _frequency(source, name, numeric["frequency_hz"][idx[0]]),
                            float(numeric["load_N"][idx[0]]), float(numeric["release_time_s"][idx[0]]),
                            numeric["time_s"][idx], numeric["total_length_mm"][idx], numeric["force_N"][idx]))
    return check_trials(trials, source)


def read_trials(path: str | Path, mapping: dict[str, str] | None = None, frequency: int | None = None) -> list[Trial]:
    """Trials from a TRIALS file or a rig's own export (:mod:`.rigfile`: its formats, column
    names, units, a detected release time, ``frequency`` for a missing frequency column); bad
    input: one-line InputError.  :func:`read_rig` also says which release times were detected."""
    return read_rig(path, mapping, frequency)[0]


def read_rig(path: str | Path, mapping: dict[str, str] | None = None, frequency: int | None = None
             ) -> tuple[list[Trial], dict[str, float]]:
    """:func:`read_trials`, and {trial: detected release time (s)} for a file without one."""
    df, found = rig_frame(path, mapping, frequency)
    return from_frame(df, str(path)), found


def to_frame(trials: list[Trial]) -> pd.DataFrame:
    """The trials as one TRIALS table (the inverse of :func:`from_frame`)."""
    parts = [pd.DataFrame({"trial": t.name, "frequency_hz": t.frequency_hz, "load_N": t.load_N,
                           "release_time_s": t.release_time_s, "time_s": t.time_s,
                           "total_length_mm": t.length_mm, "force_N": t.force_N}) for t in trials]
    return pd.concat(parts, ignore_index=True)


def _ar1(z: np.ndarray, rho: float) -> np.ndarray:
    """White Gaussian z as a stationary AR(1) with lag-1 correlation rho and z's variance."""
    if rho == 0.0:
        return z
    from scipy.signal import lfilter

    c = math.sqrt(1 - rho * rho)
    return np.concatenate([z[:1], lfilter([c], [1.0, -rho], z[1:], zi=[rho * z[0]])[0]])


def measured(frame: pd.DataFrame, name: str, rng: np.random.Generator | None = None, rate_hz: float = 1000.0,
             length_noise_mm: float = 0.0, force_noise_N: float = 0.0, offset_s: float = 0.0,
             rho: float = 0.0) -> Trial:
    """A simulated Model 9 frame as an experimenter's trial: resampled at ``rate_hz`` from
    ``offset_s`` (linear interpolation of the solver's samples; the default rate divides the
    solver's 10 kHz, so it is plain decimation), with Gaussian noise added: independent from
    sample to sample, or with ``rho`` > 0 a stationary AR(1) with that lag-1 correlation and the
    same marginal sd.  Only the protocol (frequency, load, release time) is taken from the frame's
    attrs."""
    meta = frame.attrs["musclepipe"]
    t_sim = frame["time_s"].to_numpy()
    n = int(math.floor((t_sim[-1] - offset_s) * rate_hz + 1e-9)) + 1
    t = offset_s + np.arange(n) / rate_hz
    length = np.interp(t, t_sim, frame["total_length_mm"].to_numpy())
    force = np.interp(t, t_sim, frame["se_force_N"].to_numpy())
    if rng is not None:
        length = length + _ar1(rng.normal(0.0, length_noise_mm, n), rho)
        force = force + _ar1(rng.normal(0.0, force_noise_N, n), rho)
    return Trial(name, int(meta["frequency_hz"]), float(meta["load_N"]), float(meta["parameters"]["release_time"]),
                 t, length, force)
