"""Trials from a Model 9 sweep's traces (``configs/quick-release.toml``, ``make quick-release``),
turned into what a rig would record: resampled at a rate >= 1 kHz, with sensor noise added.

The thesis protocol's seven loaded runs at one frequency (held at 50 mm, released at 1 s, loads
0.05..0.95 Fmax; §4.3.9) are read through :func:`musclepipe.analysis.quickrelease.runs.thesis_runs`,
the same runs the quick-release analysis reads.  Only the protocol (frequency, load, release
time) and the two measured signals reach the estimator.  :func:`trials_from_config` reads instead
every Model 9 run that a protocol config describes (``configs/identify-protocol.toml``, written by
``musclepipe identify-design``), whatever its clamps, loads and record lengths.
"""

from __future__ import annotations

from pathlib import Path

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


def trials_from_config(data, config, frequency: int = 100, *, rate_hz: float = 1000.0, length_noise_um: float = 1.0,
                       force_noise_frac: float = 0.01, seed: int = 0) -> list[Trial]:
    """Every Model 9 run at ``frequency`` that the sweep config ``config`` describes, from the
    dataset ``data``, as a rig records it; the force noise is ``force_noise_frac`` of the largest
    isometric force among the runs' holds (one transducer for all trials)."""
    from musclepipe.errors import InputError
    from musclepipe.numerics.quantities import saturation_point
    from musclepipe.pipeline import expand, load_config, load_run

    runs = [r for r in expand(load_config(config)) if r.model == 9 and r.frequency == int(frequency)]
    if not runs:
        raise InputError(f"{config}: no Model 9 runs at {frequency} Hz")
    frames = []
    for r in runs:
        try:
            frames.append(load_run(Path(data), r.run_id))
        except KeyError:
            raise InputError(f"run {r.describe()} is not in {str(data)!r}: run `musclepipe sweep {config} --data "
                             f"{data}` first") from None
    sigma_f = force_noise_frac * max(saturation_point(f) for f in frames)
    rng = np.random.default_rng(seed)
    trials = [measured(f, f"trial{j}", rng, rate_hz, length_noise_um * 1e-3, sigma_f) for j, f in enumerate(frames)]
    return check_trials(trials, str(data))
