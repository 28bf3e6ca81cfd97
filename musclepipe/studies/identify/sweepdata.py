"""Trials from a Model 9 sweep's traces (``configs/quick-release.toml``, ``make quick-release``),
turned into what a rig would record: resampled at a rate >= 1 kHz, with sensor noise added.

The thesis protocol's seven loaded runs at one frequency (held at 50 mm, released at 1 s, loads
0.05..0.95 Fmax; §4.3.9) are read through :func:`musclepipe.analysis.quickrelease.runs.thesis_runs`,
the same runs the quick-release analysis reads.  Only the protocol (frequency, load, release
time) and the two measured signals reach the estimator.
"""

from __future__ import annotations

import numpy as np

from musclepipe.studies.identify.trials import Trial, check_trials, measured


def trials_from_sweep(data, frequency: int = 100, *, rate_hz: float = 1000.0, length_noise_um: float = 1.0,
                      force_noise_frac: float = 0.01, seed: int = 0, duration_s: float | None = 1.2) -> list[Trial]:
    """The thesis protocol's trials at ``frequency`` from the sweep dataset ``data``; noise in um
    and in fractions of the hold's isometric force (0 for none), cut at ``duration_s``."""
    from musclepipe.analysis.quickrelease.runs import source, thesis_runs

    rng = np.random.default_rng(seed)
    trials = []
    for j, rel in enumerate(thesis_runs(source(data), (int(frequency),))):
        frame = rel.frame
        if duration_s is not None:
            frame = frame[frame["time_s"] <= duration_s + 1e-9]
            frame.attrs = rel.frame.attrs
        trials.append(measured(frame, f"load{j}", rng, rate_hz, length_noise_um * 1e-3,
                               force_noise_frac * rel.fmax))
    return check_trials(trials, str(data))
