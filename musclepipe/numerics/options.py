"""The options of a simulation, as one frozen value (:class:`SimOptions`): what
:func:`musclepipe.simulate`, :func:`musclepipe.simulate_batch`, :func:`musclepipe.summarize_batch`
and :class:`musclepipe.numerics.sliced.SlicedRun` take beside the model and the runs.  Checked
once, when made; the entry points take either ``options=SimOptions(...)`` or the same names as
keywords."""

from __future__ import annotations

import difflib
from dataclasses import dataclass, fields

from musclepipe.errors import InputError
from musclepipe.model.catalogue import End
from musclepipe.model.parameters import check_number
from musclepipe.model.protocols import Excitation, ReflexPhase, as_excitation
from musclepipe.model.relations import THESIS_RELATIONS, Relations, as_relations
from musclepipe.model.validate import check_bool, check_choice
from musclepipe.numerics import layout
from musclepipe.numerics.steps import check_substeps

#: Every sample column but ``time_s`` (always present), in DataFrame order
#: (:data:`musclepipe.numerics.layout.COLUMNS`).
COLUMNS = layout.COLUMN_NAMES
#: The default columns of a run without an excitation: all but the activation part's.
THESIS_COLUMNS = tuple(c.name for c in layout.COLUMNS if not c.activation)
_NAMES = frozenset(COLUMNS)


def check_columns(columns: object, activation: bool = False) -> tuple[str, ...]:
    """The sample columns to compute and keep, in frame order; None: all of :data:`COLUMNS`
    with the activation part (``activation``), else :data:`THESIS_COLUMNS`."""
    if columns is None:
        return COLUMNS if activation else THESIS_COLUMNS
    if (isinstance(columns, (str, bytes)) or not hasattr(columns, "__iter__")
            or not all(isinstance(c, str) for c in columns)):  # type: ignore[union-attr]
        raise InputError(f"columns {columns!r} is not a list of column names")
    wanted = set(columns) - {"time_s"}  # type: ignore[arg-type]
    for name in sorted(wanted):
        if name not in _NAMES:
            close = difflib.get_close_matches(name, COLUMNS, n=3, cutoff=0.5)
            hint = f"did you mean {', '.join(close)}?" if close else f"columns are time_s, {', '.join(COLUMNS)}"
            raise InputError(f"unknown column {name!r}; {hint}")
    return tuple(c for c in COLUMNS if c in wanted)


@dataclass(frozen=True)
class SimOptions:
    """How to simulate, beside the model and the runs (each as :func:`musclepipe.simulate`
    documents it): duration (s; None: the thesis's for the model), a single twitch, the end
    condition (None: the model's), the reflex's phase form, RK4 substeps (None: automatic), the
    sample columns (None: all; given, they are kept in frame order), the fv/fl relations (a
    :class:`Relations` or a file; None: the thesis's) and the excitation (None: the thesis's
    twitch train; a level in [0, 1], ``{"times": [...], "levels": [...]}`` or an
    :class:`~musclepipe.model.protocols.Excitation`).  Checked and normalised when made: an
    :class:`InputError` names a bad one."""

    duration: float | None = None
    twitch: bool = False
    end: End | None = None
    reflex_phase: ReflexPhase = ReflexPhase.PRODUCT
    substeps: int | None = None
    columns: tuple[str, ...] | None = None
    relations: Relations = THESIS_RELATIONS
    excitation: Excitation | None = None

    def __post_init__(self) -> None:
        put = object.__setattr__
        if self.duration is not None:
            put(self, "duration", check_number("duration", self.duration, "s", positive=True))
        put(self, "twitch", check_bool("twitch", self.twitch))
        if self.end is not None:
            put(self, "end", check_choice("end", self.end, End))
        put(self, "reflex_phase", check_choice("reflex_phase", self.reflex_phase, ReflexPhase))
        put(self, "substeps", check_substeps(self.substeps))
        put(self, "relations", as_relations(self.relations))
        put(self, "excitation", as_excitation(self.excitation))
        if self.excitation is not None and self.twitch:
            raise InputError("twitch and excitation both say how the CE is driven: pass one of them")
        put(self, "columns", check_columns(self.columns, self.excitation is not None))


_DEFAULTS = {f.name: f.default for f in fields(SimOptions)}
_DEFAULTS["relations"] = None  # the keyword's default (the thesis's tables)


def options_of(options: SimOptions | None, **keywords) -> SimOptions:
    """``options``, or a :class:`SimOptions` of the keywords; both given (a keyword not at its
    default beside ``options``) is an :class:`InputError`, as it is ambiguous."""
    if options is None:
        return SimOptions(**keywords)
    if not isinstance(options, SimOptions):
        raise InputError(f"options {type(options).__name__} is not a SimOptions")
    given = sorted(k for k, v in keywords.items() if v is not _DEFAULTS[k] and v != _DEFAULTS[k])
    if given:
        raise InputError(f"pass options= or the keywords {', '.join(given)}, not both")
    return options
