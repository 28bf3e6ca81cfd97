"""musclepipe: Zeren (2007)'s nine Simulink muscle models as a verified, fast simulator.

One run, its thesis quantities (§5.1) and a run with a parameter changed (a value may carry a
unit, :mod:`musclepipe.model.units`):

>>> import musclepipe as mp
>>> df = mp.simulate(4, 100, load=5.0)          # Model 4, 100 Hz, 5 N on Body3, 2 s (the thesis's)
>>> len(df), list(df.columns[:3])
(20001, ['time_s', 'total_length_mm', 'ce_length_mm'])
>>> round(mp.saturation_point(df), 2), round(mp.ending_point(df), 2)    # N, mm
(4.98, 27.89)
>>> stiff = mp.simulate(4, 100, load=5.0, overrides={"se_stiffness": "3 N/mm"})
>>> stiff.attrs["musclepipe"]["parameters"]["se_stiffness"]             # N/m inside
3000.0

Many runs of one model at once (a parameter study; examples/parameter_study.ipynb), a sweep
config from Python, and the usual panels:

>>> results = mp.simulate_batch(4, [mp.RunSpec(100, 5.0, {"se_stiffness": k}) for k in (750, 1500, 3000)])
>>> [round(mp.saturation_point(r.frame), 2) for r in results]
[5.0, 4.98, 4.97]
>>> fig = mp.plot([r.frame for r in results])  # force, lengths, velocity (+ Ia for Models 7-8)

``mp.simulate_to(path, model, frequency, ...)`` writes a run longer than memory to a Parquet or
CSV file as it is computed (docs/limits.md).  ``mp.sweep(config, data, overrides)`` runs a sweep config as ``musclepipe sweep`` does
(:mod:`musclepipe.pipeline.sweep`); ``mp.THESIS`` holds the parameters (``musclepipe params``
prints them).  Classes, reached as attributes and kept out of
``help(musclepipe)`` and ``from musclepipe import *``: ``RunSpec``, ``BatchResult``, ``Model``,
``End``, ``Parameter``, ``Protocol``, ``ReflexPhase``, ``Stimulation``, ``Relations`` and the
errors ``InputError`` (bad input, one line), ``SimulationDiverged``, ``MusclepipeError``.

The public names are loaded on first use, so that ``import musclepipe`` and ``musclepipe
--help`` do not pay for numba, pandas and scipy; the first ``musclepipe.simulate`` imports the
numerics layer.

Layers (each subpackage's docstring says what it may import; ``tests/test_layers.py`` checks):
``errors`` <- ``model`` <- ``numerics`` <- ``pipeline`` <- ``analysis`` <- ``studies`` <- ``cli``.
"""

from __future__ import annotations

import importlib
import sys
import types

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
    "Excitation": "musclepipe.model.protocols",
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
    "SIMULATOR_VERSION": "musclepipe.numerics.version",
    "BatchResult": "musclepipe.numerics.solve",
    "RunSpec": "musclepipe.numerics.solve",
    "auto_substeps": "musclepipe.numerics.solve",
    "simulate": "musclepipe.numerics.solve",
    "simulate_batch": "musclepipe.numerics.solve",
    "SimOptions": "musclepipe.numerics.options",
    "simulate_to": "musclepipe.pipeline.stream",  # a long run written slice by slice (docs/limits.md)
    "sweep": "musclepipe.pipeline.sweep",
    "plot": "musclepipe.analysis.plotting",
}

#: what ``from musclepipe import *`` gives and ``help(musclepipe)`` documents: the functions and
#: data a notebook calls.  The classes stay attributes (``mp.RunSpec``): pydoc would print each
#: dataclass's and enum's generated methods, ~1,500 lines that hide the functions.
__all__ = [n for n in _EXPORTS if not n[:1].isupper() or n.isupper()]


class _Package(types.ModuleType):
    """The package's module type: public names load on first use (attribute look-up), so that
    ``import musclepipe`` and ``musclepipe --help`` do not pay for numba, pandas and scipy.  As
    methods of the module's type, not module functions, they stay out of ``help(musclepipe)``."""

    def __getattr__(self, name: str):
        module = _EXPORTS.get(name)
        if module is None:
            raise AttributeError(f"module 'musclepipe' has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(self, name, value)  # later look-ups skip __getattr__
        return value

    def __dir__(self) -> list[str]:
        return sorted(set(vars(self)) | set(_EXPORTS))  # the classes too: tab completion finds mp.RunSpec


sys.modules[__name__].__class__ = _Package
