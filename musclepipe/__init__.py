"""musclepipe: Zeren (2007)'s nine Simulink muscle models as a verified, fast simulator."""

from musclepipe.errors import InputError, MusclepipeError, SimulationDiverged
from musclepipe.model.catalogue import MODELS, End, Model, get_model
from musclepipe.model.parameters import THESIS, Parameter, resolve
from musclepipe.model.protocols import Protocol, ReflexPhase, Stimulation
from musclepipe.model.relations import FREQUENCIES_HZ
from musclepipe.numerics.quantities import ending_point, saturation_point
from musclepipe.numerics.solve import (
    SIMULATOR_VERSION,
    BatchResult,
    RunSpec,
    auto_substeps,
    simulate,
    simulate_batch,
)

__all__ = [
    "MODELS", "End", "Model", "get_model", "InputError", "MusclepipeError", "SimulationDiverged",
    "THESIS", "Parameter", "resolve", "Protocol", "ReflexPhase", "Stimulation", "ending_point",
    "saturation_point", "FREQUENCIES_HZ", "SIMULATOR_VERSION", "BatchResult", "RunSpec",
    "auto_substeps", "simulate", "simulate_batch",
]
__version__ = "0.1.0"
