"""Studies that run the simulator to answer a question the thesis did not ask.

Holds fv identification from quick-release trials (``identify/``) and global
sensitivity analysis over summary sweeps (``sensitivity/``).  A study makes runs
(through :mod:`musclepipe.numerics.solve` or the sweep machinery of :mod:`musclepipe.pipeline`)
and writes its results as files (CSV, PNG) that the report in :mod:`musclepipe.analysis` reads;
data flow one way, so the analysis layer never imports a study.

May import: :mod:`musclepipe.errors`, :mod:`musclepipe.model`, :mod:`musclepipe.numerics`,
:mod:`musclepipe.pipeline`, :mod:`musclepipe.analysis`, and numpy, pandas, pyarrow, scipy,
matplotlib.  Never the cli layer; ``tests/test_layers.py`` checks this.
"""
