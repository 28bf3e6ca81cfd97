"""The ``musclepipe`` command (typer): the top layer, a thin shell over the others.

Holds the commands (``main``: run, params, models, tables, analyze, compare, report, compile,
view, figures), ``sweep`` and ``status`` (``sweep_commands``) and the sweep progress bar
(``progress``, rich).  Heavy libraries (numba, pandas, pyarrow, matplotlib, rerun, dask) are
imported inside the commands that use them, so that ``musclepipe --help`` starts fast.

May import: every layer below (:mod:`musclepipe.errors`, :mod:`musclepipe.model`,
:mod:`musclepipe.numerics`, :mod:`musclepipe.pipeline`, :mod:`musclepipe.analysis`); nothing
imports it (``tests/test_layers.py`` checks this).
"""
