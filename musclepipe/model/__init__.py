"""The model as data: what the thesis defines, with no numerics in it.

Holds the nine models' catalogue (``catalogue``: parts and end condition of each, §4.3.2), the
parameter set with units and thesis sources (``parameters``), protocols (``protocols``: end
condition, stimulation, reflex phase form), the fv and fl relations (``relations``, §4.3.1) and
the thesis's reported tables (``thesis``, with ``data/thesis_tables.csv`` as package data read
through ``importlib.resources``).

May import: :mod:`musclepipe.errors`, the standard library, numpy and pandas.  Never a higher
layer (numerics, pipeline, analysis, cli); ``tests/test_layers.py`` checks this.
"""
