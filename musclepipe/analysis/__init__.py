"""From runs to the thesis's results: tables, claims, quick release, figures, recordings, report.

Holds the saturation and ending points of a sweep dataset and their comparison with Tables
5.1-5.5 (``points``), the reproduced tables and the claims ledger as Markdown (``tables``,
``claims``), the Model-9 quick-release analysis (``quickrelease/``), the chapter-5 figures
(``figures``, matplotlib), rerun recordings (``recording/``) and REPORT.md/.html (``report``).

May import: :mod:`musclepipe.errors`, :mod:`musclepipe.model`, :mod:`musclepipe.numerics`,
:mod:`musclepipe.pipeline` (reading datasets, provenance), and numpy, pandas, pyarrow, scipy,
matplotlib, rerun-sdk.  Never the cli layer; ``tests/test_layers.py`` checks this.
"""
