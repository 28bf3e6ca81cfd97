"""What the runs say about the thesis: sweep points and the judged Tables 5.1-5.5 (``points``,
``tables``), the claims ledger (``claims``), the quick-release analysis of Model 9
(``quickrelease/``), the chapter-5 figures (``figures``), rerun recordings (``recording/``) and
the report (``report``).

Layer: may import musclepipe.errors, model, numerics and pipeline; never cli (the CLI imports
this package, lazily, command by command)."""
