"""musclepipe: Zeren (2007)'s nine Simulink muscle models as a verified, fast simulator.

The public names below are loaded on first use (PEP 562 module ``__getattr__``), so that
``import musclepipe`` and ``musclepipe --help`` do not pay for numba, pandas and scipy; the
first ``musclepipe.simulate`` imports the numerics layer.

Layers (each subpackage's docstring says what it may import; ``tests/test_layers.py`` checks):
``errors`` <- ``model`` <- ``numerics`` <- ``pipeline`` <- ``analysis`` <- ``studies`` <- ``cli``.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS = {
    "InputError": "musclepipe.errors",
    "MusclepipeError": "musclepipe.errors",
    "SimulationDiverged": "musclepipe.errors",
    "MODELS": "musclepipe.model.catalogue",
    "End": "musclepipe.model.catalogue",
    "Model": "musclepipe.model.catalogue",
    "get_model": "musclepipe.model.catalogue",
    "THESIS": "musclepipe.model.parameters",
    "Parameter": "musclepipe.model.parameters",
    "resolve": "musclepipe.model.parameters",
    "Protocol": "musclepipe.model.protocols",
    "ReflexPhase": "musclepipe.model.protocols",
    "Stimulation": "musclepipe.model.protocols",
    "FREQUENCIES_HZ": "musclepipe.model.relations",
    "Relations": "musclepipe.model.relations",
    "THESIS_RELATIONS": "musclepipe.model.relations",
    "load_relations": "musclepipe.model.relations",
    "summarize": "musclepipe.numerics.summary",
    "summarize_batch": "musclepipe.numerics.batch_summary",
    "ending_point": "musclepipe.numerics.quantities",
    "saturation_point": "musclepipe.numerics.quantities",
    "SIMULATOR_VERSION": "musclepipe.numerics.solve",
    "BatchResult": "musclepipe.numerics.solve",
    "RunSpec": "musclepipe.numerics.solve",
    "auto_substeps": "musclepipe.numerics.solve",
    "simulate": "musclepipe.numerics.solve",
    "simulate_batch": "musclepipe.numerics.solve",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'musclepipe' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
