"""Errors a user can cause (bad input) or meet (a run that diverges)."""


class MusclepipeError(Exception):
    """Base class; the CLI prints these as one line and exits non-zero."""


class InputError(MusclepipeError, ValueError):
    """A bad model, frequency, load, parameter or option; nothing has been run or written."""


class SimulationDiverged(MusclepipeError, ArithmeticError):
    """The state became NaN/inf; carries the model, the parameters that differ and the time."""

    def __init__(self, message: str, time_s: float):
        super().__init__(message)
        self.time_s = time_s
