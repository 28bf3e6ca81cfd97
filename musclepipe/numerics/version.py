"""The simulator's version, part of every run's content address (:mod:`musclepipe.pipeline.expand`).

A module of its own, without numba, so that the layers above can hash a run (``expand``, ``analyze``,
``status``) without loading the compiled kernel (~1.2 s of a fresh process).
"""

SIMULATOR_VERSION = "3"  # bump when a change alters any simulated number
