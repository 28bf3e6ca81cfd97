"""The simulator: the compiled integrator and what drives and checks it.

Holds the numba kernel's parts (``kernel``: right-hand side, RK4 step, spindle, fl, energy), the
loop over sample hits that runs several runs side by side (``lanes``), the entry points
``simulate`` and ``simulate_batch`` (``solve``), the summary rows of a batch straight from the
kernel's arrays, no DataFrame per run (``batch_summary``: the summaries-only sweeps), the DataFrames over the kernel's output
(``frames``, ``buffers``), the derived quantities (``quantities``: saturation and ending points,
§5.1), the independent scipy reference solver (``reference``) and ``musclepipe compile``
(``warmup``).  On import, ``jitcache`` clears numba's cache files of the kernel modules when
their sources (or the model layer's) changed since the cache was written: numba itself only
watches each function's own file, and the kernel's indices live in ``layout.py``.

May import: :mod:`musclepipe.errors`, :mod:`musclepipe.model`, numpy, numba, pandas, scipy.
Never a higher layer (pipeline, analysis, cli); ``tests/test_layers.py`` checks this.
"""

from musclepipe.numerics.jitcache import invalidate_stale as _invalidate_stale

_invalidate_stale()
