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


def read_utf8(path, what: str) -> str:
    """The text of a user's file (``what``: "relations file", "prior file"), or a one-line
    :class:`InputError` when it is not UTF-8 or cannot be read (instead of a UnicodeDecodeError
    traceback from deep inside a parser)."""
    from pathlib import Path

    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read {what} {str(path)!r}: {exc.strerror or exc}") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise InputError(f"{what} {str(path)!r} is not UTF-8 text (byte 0x{raw[exc.start]:02x} on line {line}); "
                         "save it as UTF-8") from None
