"""Global sensitivity analysis of the thesis's quantities (docs/sensitivity.md).

    cfg = load_study("configs/sensitivity-thesis.toml")
    result = run_study(cfg, "reports/sensitivity", data="data")       # the simulator, as a sweep
    result = run_study(cfg, "out", function=f)                        # or any function of the points

Modules: config (the ``[sensitivity]`` TOML and its checks), design (SALib's samplers and
analysers, complete blocks), study (evaluate -> analyse -> files), plot (``indices.png``).
"""

from musclepipe.studies.sensitivity.config import StudyConfig, load_study, study_from_dict
from musclepipe.studies.sensitivity.design import Design, analyze, sample
from musclepipe.studies.sensitivity.study import StudyResult, analyze_tables, run_study

__all__ = ["Design", "StudyConfig", "StudyResult", "analyze", "analyze_tables", "load_study", "run_study", "sample",
           "study_from_dict"]
