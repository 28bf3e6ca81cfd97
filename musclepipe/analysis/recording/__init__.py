"""Rerun recordings (``.rrd``) of runs, with a blueprint laid out like the thesis's scopes.

    write_recording(frames, "runs.rrd")    # one DataFrame of simulate()/load_run(), or many
    view("runs.rrd")                       # opens the Rerun viewer on it
    read_back("runs.rrd")                  # entity path -> samples, for tests

Layout of a recording.  Each run gets an entity prefix named from its ``attrs["musclepipe"]``
(``/runs/m4_f100_ef5``, ``/runs/m1_f100_ef0_twitch_pe_damping500``; a name two runs would share
gets the run_id's first 8 characters, or a counter, appended).  One run: under it, one entity per
scope, each holding the scope's signals as one multi-series ``Scalars`` column on the
``sim_time`` timeline (a duration, in ns: ``round(time_s * 1e9)``), like a Simulink Mux feeding a
Scope::

    /runs/<run>/forces            SE force, left SE force, CE force, spindle force       N
    /runs/<run>/lengths           total length, CE length, spindle SE length             mm
    /runs/<run>/velocities        CE velocity, CE velocity filtered                      cm/s
    /runs/<run>/spindle_velocity  spindle SE velocity filtered (the Ia input)            mm/s
    /runs/<run>/ia                Ia firing rate, stimulus frequency                     Hz
    /runs/<run>/factors           fv and fl factors                                      -
    /runs/<run>/energy            CE work, load work, dissipated, stored (groups= only)  J

Several runs: one entity per signal, ``/runs/<run>/<scope>/<column>``
(``/runs/m4_f100_ef5/forces/se_force_N``), styled statically in its run's colour (its position
among its model's runs) and named by the run, so that a model's overlays need no blueprint
overrides (with them, the web viewer of rerun 0.41 ingested nothing of the thesis recording for
minutes; CHANGELOG.md).  Model 9 runs add ``/runs/<run>/release``, one point at the release.

A signal is recorded only where the run has it: spindle signals and the Ia rate for models with a
spindle, fv/fl factors for models with those relations, never an all-NaN column (and only columns
the frame has: a sweep's ``output.columns`` may have dropped some).  Series names and colours are
logged once per entity (static).  Values are stored as float64 (rerun's ``Scalar`` type), so a
float64 frame comes back bit for bit and a float32 one (``precision = "float32"`` sweeps) widened
exactly.  Sizes and write times: docs/performance.md.

The blueprint: one run -> a 2-column grid of time-series views (Forces, Lengths, CE velocity,
spindle SE velocity, Ia, fv/fl), one per scope the run has, on the ``sim_time`` timeline.
Several runs -> a tab per model (in model order) with a view per signal overlaying the model's
runs, a colour and a legend entry each, the y axis robust to one divergent run.

Modules: :mod:`.layout` (scopes, signals, run names, styles, blueprint), :mod:`.writing`
(:func:`write_recording`, :func:`read_back`), :mod:`.viewer` (:func:`view`).
"""

from musclepipe.analysis.recording.layout import (
    DEFAULT_GROUPS,
    GROUPS,
    MAX_LEGEND_SERIES,
    ROOT,
    SIGNALS,
    TIMELINE,
    RecordingError,
    Signal,
)
from musclepipe.analysis.recording.viewer import rerun_cli, view, viewer_command
from musclepipe.analysis.recording.writing import read_back, write_recording

__all__ = ["write_recording", "read_back", "view", "viewer_command", "rerun_cli", "RecordingError",
           "GROUPS", "DEFAULT_GROUPS", "SIGNALS", "Signal", "TIMELINE", "ROOT",
           "MAX_LEGEND_SERIES"]
