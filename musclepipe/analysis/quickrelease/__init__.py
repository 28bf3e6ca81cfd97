"""Quick-release analysis of Model 9 (§2.3, §4.3.9, §5.9; docs/spec.md §8).

**The thesis's methods** (:mod:`.thesis_methods`; given data only: the total length, the load,
Fmax): upper and middle points of the post-release oscillation of the total length, five curve
fits each, and the maximum negative derivative; each gives one velocity per load, compared with
the implemented fv as the thesis does, on each frequency's own table.  **The round trip**
(:mod:`.inversion`; handed every true parameter, noise-free samples on the solver's grid): the
exact inversion of the documented model, a test of the simulator and not a method.  The
experimenter's method, from measured length and force with the parameters unknown, is
``musclepipe identify`` (``docs/identify.md``).

One module per job:

* :mod:`.runs` -- the Model 9 runs of the thesis protocol and of our wide protocol (read from the dataset, cached);
* :mod:`.thesis_methods` -- upper/middle points, the fits, the derivative method;
* :mod:`.inversion` -- the round trip: :func:`reconstruct`, :func:`roundtrip_table`, the ablations, :func:`sensitivity`;
* :mod:`.scoring` -- :func:`quick_release_table`, the thesis methods' rms fv error per frequency;
* :mod:`.diagnosis` -- why the thesis's methods fail, in numbers; :func:`damper_cap`;
* :mod:`.prose` -- the Markdown notes and the diagnosis paragraph the report quotes;
* :mod:`.outputs` -- :func:`write_report`: ``quick_release.csv``, ``quick_release_diagnosis.csv``,
  ``quick_release_roundtrip.csv`` and ``quick_release_notes.md``.

Everything here comes from the Model 9 runs of ``configs/quick-release.toml`` in a sweep
dataset (:func:`source`: a :class:`~musclepipe.analysis.runs.RunSource`; every function that
reads runs takes one, or a data directory, as its first argument).  ``python -m
musclepipe.analysis.quickrelease [DIR] [--data DATA]`` writes the files (defaults: ``reports``,
``data``).  The names
below are re-exported so that callers write ``qr.<name>`` (``from musclepipe.analysis import
quickrelease as qr``).
"""

from musclepipe.analysis.quickrelease.diagnosis import damper_cap, diagnosis
from musclepipe.analysis.quickrelease.inversion import (
    ABLATIONS,
    DRIVE_FLOOR,
    MIN_PER_BIN,
    N_BINS,
    ROUNDTRIP_METHODS,
    PERTURBATIONS,
    ROUNDTRIP_COLUMNS,
    SG_ORDER,
    SG_WINDOW,
    STIM_GUARD_S,
    TARGET_RMS,
    binned_relation,
    body1_response,
    observed_signals,
    ours_samples,
    reconstruct,
    reconstruct_run,
    rms,
    roundtrip_table,
    sensitivity,
    twitch_g,
)
from musclepipe.analysis.quickrelease.outputs import DIAGNOSIS_CSV, NOTES_MD, ROUNDTRIP_CSV, TABLE_CSV, write_report
from musclepipe.analysis.quickrelease.prose import diagnosis_paragraph, notes_markdown
from musclepipe.analysis.quickrelease.runs import (
    DURATION_S,
    LOAD_FRACTIONS,
    MODEL,
    QUICK_RELEASE_CONFIGS,
    THESIS_FREQUENCIES_HZ,
    WIDE_U_M_S,
    Release,
    fmax,
    optimal_hold_length,
    release_index,
    source,
    thesis_runs,
    wide_protocol,
)
from musclepipe.analysis.quickrelease.scoring import COLUMNS, GIVEN, quick_release_table
from musclepipe.analysis.quickrelease.thesis_methods import (
    FIT_FORMS,
    POINTS,
    RATE_BOUND,
    THESIS_METHODS,
    derivative_velocity,
    extremes,
    fit_slope,
    middle_points,
    table_vmax,
    thesis_method_velocities,
    thesis_points,
    upper_points,
)
from musclepipe.model.relations import FL_FACTOR, VMAX_CM_S

__all__ = [
    "ABLATIONS", "COLUMNS", "DIAGNOSIS_CSV", "DRIVE_FLOOR", "DURATION_S", "FIT_FORMS", "FL_FACTOR", "GIVEN", "LOAD_FRACTIONS",
    "MIN_PER_BIN", "MODEL", "QUICK_RELEASE_CONFIGS", "NOTES_MD", "N_BINS", "ROUNDTRIP_METHODS", "PERTURBATIONS", "POINTS", "RATE_BOUND", "ROUNDTRIP_COLUMNS", "ROUNDTRIP_CSV",
    "Release", "SG_ORDER", "SG_WINDOW", "STIM_GUARD_S", "TABLE_CSV", "TARGET_RMS", "THESIS_FREQUENCIES_HZ",
    "THESIS_METHODS", "VMAX_CM_S", "WIDE_U_M_S", "binned_relation", "body1_response", "damper_cap", "derivative_velocity",
    "diagnosis", "diagnosis_paragraph", "extremes", "fit_slope", "fmax", "middle_points", "notes_markdown",
    "observed_signals", "optimal_hold_length", "ours_samples", "quick_release_table", "reconstruct",
    "reconstruct_run", "release_index", "rms", "roundtrip_table", "sensitivity", "source", "table_vmax", "thesis_method_velocities", "thesis_points",
    "thesis_runs", "twitch_g", "upper_points", "wide_protocol", "write_report",
]
