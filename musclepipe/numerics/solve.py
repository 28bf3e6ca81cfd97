"""One solve entry point (:func:`simulate`) and its batch form (:func:`simulate_batch`).

Both validate their input, resolve the thesis parameters with the overrides, call the compiled
kernel (:mod:`musclepipe.numerics.kernel`) and return the samples as a :class:`pandas.DataFrame` with one
row per sample hit (every ``filter_period``, 1e-4 s by default), in the thesis's units.
"""

from __future__ import annotations

import copy
import functools
import math
import operator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from musclepipe.errors import InputError, SimulationDiverged
from musclepipe.model.catalogue import End, Model, get_model
from musclepipe.model.parameters import ACTIVATION, check_number, resolve
from musclepipe.model.protocols import Excitation, Protocol, ReflexPhase, Stimulation, default_protocol
from musclepipe.model.relations import THESIS_RELATIONS, Relations, check_frequency
from musclepipe.model.validate import check_mapping, check_real
from musclepipe.numerics import buffers, frames, kernel, lanes, layout, limits, watch
from musclepipe.numerics.options import COLUMNS, SimOptions, check_columns, options_of
from musclepipe.numerics.steps import FINE_FACTOR, FINE_WINDOW_TAUS, auto_substeps, check_substeps, fine_window
from musclepipe.numerics.tables import kernel_tables
from musclepipe.numerics.version import SIMULATOR_VERSION

if TYPE_CHECKING:  # frames import it where they are made (:mod:`.frames`)
    import pandas as pd

__all__ = ["COLUMNS", "SIMULATOR_VERSION", "BatchResult", "RunSpec", "SimOptions", "FINE_FACTOR", "FINE_WINDOW_TAUS",
           "auto_substeps", "check_columns", "check_frequency", "check_substeps", "chunk_runs", "fine_window",
           "simulate", "simulate_batch"]


_FRAME = {c.name: (i, c.scale) for i, c in enumerate(layout.COLUMNS)}


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch: base frequency (Hz), load ef (N), parameter overrides and, optionally,
    this run's own fv/fl tables (``relations``, a :class:`Relations`; None: the call's).  Per-run
    tables let one batch carry runs that differ only in a table, as the columns of a
    finite-difference Jacobian over fv nodes do (:mod:`musclepipe.studies.identify`)."""

    frequency: float
    load: float = 0.0
    overrides: Mapping[str, object] = field(default_factory=dict)
    relations: Relations | None = None

    def __post_init__(self) -> None:
        # types here, ranges at use: the allowed frequencies depend on the relations of the call
        check_real("RunSpec frequency", self.frequency, "Hz")
        check_real("RunSpec load", self.load, "N")
        if self.overrides is None:  # a mapping, as the annotation says; {} for none
            raise InputError("RunSpec overrides None is not a mapping of parameter names to values (use {})")
        object.__setattr__(self, "overrides", check_mapping("RunSpec overrides", self.overrides))
        if self.relations is not None and not isinstance(self.relations, Relations):
            raise InputError(f"RunSpec relations {self.relations!r} is not a Relations (or None: the call's)")

    def tables(self, call: Relations) -> Relations:
        """The relations this run uses: its own, else the call's."""
        return call if self.relations is None else self.relations


@dataclass(frozen=True)
class BatchResult:
    spec: RunSpec
    frame: pd.DataFrame | None  # None when the run failed
    error: str | None = None


@dataclass(frozen=True)
class _Setup:
    model: Model
    protocol: Protocol
    duration: float
    relations: Relations = THESIS_RELATIONS
    excitation: Excitation | None = None
    options: SimOptions = SimOptions()

    @functools.cached_property
    def attrs_parts(self) -> tuple[dict, dict]:
        """The parts of a frame's attrs that are the same for every run of the call (built once
        per call, not per frame: a batch builds many), before and after the per-run ones."""
        pr = self.protocol
        head = {"model": self.model.number, "model_name": self.model.name, "protocol": pr.name,
                "end": pr.end.name.lower(), "stimulation": pr.stimulation.name.lower(),
                "reflex_phase": pr.reflex_phase.name.lower()}
        if self.excitation is not None:  # absent for the thesis's twitch train: its attrs are as they were
            head["excitation"] = self.excitation.metadata()
        return head, {"relations": self.relations.metadata(), "simulator_version": SIMULATOR_VERSION}

    @property
    def activation(self) -> bool:
        """Whether the CE is excitation-driven (the activation part) instead of twitch-driven."""
        return self.excitation is not None


def _setup(model, opts: SimOptions) -> _Setup:
    m = model if isinstance(model, Model) else get_model(model)
    proto = Protocol(
        end=opts.end if opts.end is not None else default_protocol(m).end,
        stimulation=Stimulation.SINGLE_TWITCH if opts.twitch else Stimulation.TETANUS,
        reflex_phase=opts.reflex_phase,
    )
    if opts.excitation is not None and m.reflex:
        raise InputError(f"model {m.number} has a reflex, which acts on the stimulus train; an excitation "
                         "drives the CE in place of that train: use a model without a reflex (1-6, 9)")
    dur = m.duration_s if opts.duration is None else opts.duration
    return _Setup(m, proto, dur, opts.relations, opts.excitation, opts)


def _n_samples(duration: float, dt: float) -> int:
    ratio = duration / dt + 1e-9
    if not ratio < 2.0**53:  # (also inf) no memory holds that many samples; the estimate says so
        raise InputError(f"duration {duration!r} s is {ratio:.3g} sample intervals of {dt} s: "
                         "more than any memory holds")
    n = int(math.floor(ratio)) + 1
    if n < 2:
        raise InputError(f"duration {duration!r} s is shorter than one filter_period ({dt} s)")
    return n


_BY_LAYOUT = operator.itemgetter(*layout.PARAMETERS)  # a run's parameters in the kernel's order
#: The activation part's parameters, present in a run's only with an excitation (or overridden):
#: the kernel's matrix has their rows in every run, read only with the part.
_ACTIVATION_DEFAULTS = {p.name: p.value for p in ACTIVATION}
_ACTIVATION_NAME = ACTIVATION[0].name


def kernel_inputs(setup: _Setup, specs: Sequence[RunSpec], params: Sequence[dict], substeps, n_samples,
                  columns: tuple[str, ...], last_columns: tuple[str, ...] = ()):
    """run_lanes' arguments for the runs but the span, (P, runs, tabs, parts, proto, output), with
    ``output.out`` still empty (shape (R, len(columns), 0)), and each run's substeps."""
    R = len(specs)
    prm = np.array([_BY_LAYOUT(p if _ACTIVATION_NAME in p else {**_ACTIVATION_DEFAULTS, **p}) for p in params],
                   dtype=np.float64).T.copy()
    exc = setup.excitation
    nodes = 1 if exc is None else len(exc.times)
    freqs = [check_frequency(s.frequency, s.tables(setup.relations)) for s in specs]
    nsub = np.array([auto_substeps(p) if substeps is None else int(substeps) for p in params], dtype=np.int64)
    runs = layout.Runs(
        load=np.array([s.load for s in specs], dtype=np.float64), frequency=np.array(freqs, dtype=np.float64),
        n_sub=nsub, n_fine=nsub * FINE_FACTOR, fine=np.array([fine_window(p) for p in params], dtype=np.int64),
        n_samples=n_samples,
        exc_t=np.tile(np.array(exc.times if exc else (0.0,), dtype=np.float64), (R, 1)),
        exc_u=np.tile(np.array(exc.levels if exc else (0.0,), dtype=np.float64), (R, 1)),
        exc_n=np.full(R, nodes, dtype=np.int64))
    output = layout.Output(cols=np.array([_FRAME[c][0] for c in columns], dtype=np.int64),
                           scale=np.array([_FRAME[c][1] for c in columns], dtype=np.float64),
                           out=np.empty((R, len(columns), 0)), status=np.zeros(R, dtype=np.int64),
                           fail_time=np.zeros(R), stop=np.zeros(1, dtype=np.int64),
                           last_cols=np.array([_FRAME[c][0] for c in last_columns], dtype=np.int64),
                           last_scale=np.array([_FRAME[c][1] for c in last_columns], dtype=np.float64),
                           last=np.zeros((R, len(last_columns))))
    m, pr = setup.model, setup.protocol
    parts = layout.Parts(fl=kernel.flag(m.fl), spindle=kernel.flag(m.spindle), fv=m.fv, stop=m.hard_stop,
                         reflex=m.reflex, activation=kernel.flag(setup.activation))
    proto = layout.Protocol(end_mode=int(pr.end), single_twitch=pr.stimulation is Stimulation.SINGLE_TWITCH,
                            integrated_phase=pr.reflex_phase is ReflexPhase.INTEGRATED)
    tabs = kernel_tables([s.tables(setup.relations) for s in specs], freqs)
    return (prm, runs, tabs, parts, proto, output), nsub


def new_span(args, k_begin: int, k_end: int) -> layout.Span:
    """A span of the runs of ``args`` (:func:`kernel_inputs`) with fresh working memory."""
    prm, _, tabs = args[:3]
    W = np.empty(lanes.working_length(int(prm[layout.PAR.filter_taps, 0]), tabs))  # set up by the kernel
    return layout.Span(k_begin, k_end, W, np.zeros(1, dtype=np.int64))


def call_kernel(args, span: layout.Span) -> None:
    """run_lanes(*args, span), watched (:mod:`musclepipe.numerics.watch`) when it is long."""
    runs, output = args[1], args[5]
    if span.k_begin > 0 and len(runs.load) > lanes.LANES:  # W holds one block's state
        raise ValueError(f"a resumed kernel call takes at most {lanes.LANES} runs, not {len(runs.load)}")
    steps = float(span.k_end - span.k_begin) * float(np.max(runs.n_fine)) * min(len(runs.load), lanes.LANES)
    watch.call_watched(lambda: lanes.run_lanes(*args, span), output.stop, steps)  # steps: a bound per block


def _kernel_call(setup: _Setup, specs: Sequence[RunSpec], params: Sequence[dict], substeps, n_samples,
                 columns: tuple[str, ...], last_columns: tuple[str, ...] = ()):
    """One kernel call: (out, status, fail_time, substeps, last) of the runs (last: the
    ``last_columns`` at the last sample, (R, len(last_columns)))."""
    args, nsub = kernel_inputs(setup, specs, params, substeps, n_samples, columns, last_columns)
    out = buffers.take((len(specs), len(columns), n_samples))
    output = args[5]._replace(out=out)
    args = (*args[:5], output)
    call_kernel(args, new_span(args, 0, n_samples))
    return out, output.status, output.fail_time, nsub, output.last


def run_attrs(setup: _Setup, spec: RunSpec, p: dict, n_sub: int) -> dict:
    """A run's ``attrs["musclepipe"]``: model, protocol, its config and every parameter (the
    relations' metadata shared, not copied: :func:`_frame` copies user tables per frame)."""
    head, tail = setup.attrs_parts
    attrs = {
        **head,
        "frequency_hz": spec.frequency,  # already checked: an int
        "load_N": float(spec.load),
        "duration_s": setup.duration,
        "substeps": int(n_sub),
        "overrides": {k: p[k] for k in spec.overrides},  # resolved: "30mm" is recorded as 0.03
        "parameters": dict(p),  # resolve()'s dict: every parameter, in THESIS order
        **tail,
    }
    if spec.relations is not None:  # the run's own fv/fl tables (RunSpec.relations)
        attrs["relations"] = spec.relations.metadata()
    return attrs


def _frame(setup: _Setup, spec: RunSpec, p: dict, out_j: np.ndarray, n_sub: int,
           columns: tuple[str, ...]) -> pd.DataFrame:
    """The run's samples (the kernel's output rows out_j, no copy: :mod:`musclepipe.numerics.frames`)
    with the run's model, protocol and parameters in ``attrs``."""
    df = frames.build(columns, out_j, p["filter_period"])
    df.attrs["musclepipe"] = run_attrs(setup, spec, p, n_sub)
    tail = setup.attrs_parts[1]
    if spec.relations is None and isinstance(tail["relations"], dict):  # user tables: each frame its own copy
        df.attrs["musclepipe"]["relations"] = copy.deepcopy(tail["relations"])
    return df


def _normalised(spec: RunSpec, relations: Relations) -> RunSpec:
    """The spec with its frequency an allowed int and its load a float; the spec itself when it
    already is (a RunSpec checks its types when made: no second round of checks per run)."""
    f = check_frequency(spec.frequency, spec.tables(relations))
    load = check_number("load", spec.load, "N")
    if type(spec.frequency) is int and type(spec.load) is float and f == spec.frequency and load == spec.load:
        return spec
    return RunSpec(f, load, spec.overrides, spec.relations)


def diverged_message(setup: _Setup, spec: RunSpec, t: float, n_sub: int) -> str:
    changed = ", ".join(f"{k}={v}" for k, v in dict(spec.overrides).items()) or "thesis parameters"
    return (f"model {setup.model.number} diverged (NaN/inf state) at t={t:.4f} s "
            f"with frequency={spec.frequency} Hz, load={spec.load} N, {changed}, "
            f"substeps={n_sub}; nothing was written")


def simulate(model: int, frequency: float, load: float = 0.0, duration: float | None = None,
             overrides: Mapping[str, object] | None = None, *, twitch: bool = False,
             end: End | None = None, reflex_phase: ReflexPhase = ReflexPhase.PRODUCT,
             substeps: int | None = None, columns: Sequence[str] | None = None,
             relations: Relations | str | None = None, excitation: object = None,
             options: SimOptions | None = None) -> pd.DataFrame:
    """Simulate one thesis model and return its samples.

    model: 1-9 (docs/spec.md §5) or a :class:`~musclepipe.model.catalogue.Model` (``docs/extending.md``); frequency: 20, 40, 60, 80 or 100 Hz; load: the external force ef on
    Body3 in N (no effect on the isometric Models 1 and 5); duration: s, default the thesis's
    for the model; overrides: parameter name -> value (``musclepipe params``); twitch: a single
    stimulus at t = 0 (Figs 5.7-5.10); end: replace the model's end condition; reflex_phase:
    thesis product form or integrated phase (Models 7-8); substeps: RK4 steps per sample
    interval (default from :func:`auto_substeps`); columns: the sample columns to keep
    (default all of :data:`COLUMNS` but ``activation``, which comes with an excitation;
    ``time_s`` is always there); relations: the fv/fl tables,
    a :class:`~musclepipe.model.relations.Relations` or a path to a TOML/CSV file (default the
    thesis's, :func:`musclepipe.model.relations.load_relations`); excitation: drive the CE by
    an activation state that follows this excitation (a level in [0, 1] or ``{"times": [...],
    "levels": [...]}``, :class:`~musclepipe.model.protocols.Excitation`) instead of the
    thesis's twitch train (the frequency still picks the fv/fl tables; not with a reflex or a
    single twitch); options: all of these but the duration as one
    :class:`~musclepipe.numerics.options.SimOptions` (then not as keywords).

    Raises :class:`InputError` for bad input (one line naming the argument,
    :mod:`musclepipe.model.validate`), for results that would not fit in the memory budget and
    for more than :data:`~musclepipe.numerics.limits.MAX_SUBSTEPS` substeps (both checked before
    any work, :mod:`musclepipe.numerics.limits`), and :class:`SimulationDiverged` if the state
    becomes NaN/inf.  A signal (Ctrl-C) during a long kernel call is raised within about a second
    (:mod:`musclepipe.numerics.watch`).  ``df.attrs["musclepipe"]`` holds the model, protocol
    and all parameters.
    """
    opts = options_of(options, duration=duration, twitch=twitch, end=end, reflex_phase=reflex_phase,
                      substeps=substeps, columns=columns, relations=relations, excitation=excitation)
    setup, spec, p, n = prepare_single(model, frequency, load, overrides, opts)
    columns = opts.columns
    limits.check_memory(f"duration {setup.duration:g} s", len(columns), n, p["filter_taps"], hint=STREAM_HINT)
    out, status, fail, nsub, _ = _kernel_call(setup, [spec], [p], opts.substeps, n, columns)
    if status[0] != kernel.STATUS_OK:
        raise SimulationDiverged(diverged_message(setup, spec, float(fail[0]), int(nsub[0])), float(fail[0]))
    return _frame(setup, spec, p, out[0], int(nsub[0]), columns)


#: What :func:`simulate`'s refusal past the memory budget suggests (a long run streams to a file).
STREAM_HINT = ("pass fewer columns or a shorter duration, or write it to a file in slices: "
               "musclepipe.simulate_to(path, ...), as musclepipe run does by itself (docs/limits.md)")


def prepare_single(model, frequency, load, overrides, opts: SimOptions):
    """:func:`simulate`'s checks of its input: (setup, spec, resolved parameters, samples); bad
    input raises :class:`InputError` before anything runs."""
    setup = _setup(model, opts)
    spec = RunSpec(check_frequency(frequency, setup.relations), check_number("load", load, "N"),
                   check_mapping("overrides", overrides))
    p = resolve(spec.overrides, setup.activation)
    return setup, spec, p, _n_samples(setup.duration, p["filter_period"])


#: Output bytes per kernel call in :func:`simulate_batch`: chunks of whole LANES blocks up to
#: this size.  Below glibc's largest mmap threshold (32 MB) the buffers of one call are reused
#: by the next instead of being mapped (and page-faulted) afresh, which costs more here than
#: simulating the samples.
CHUNK_BYTES = 24 << 20


def chunk_runs(n_samples: int, n_columns: int) -> int:
    """Runs per kernel call of :func:`simulate_batch` (whole LANES blocks within CHUNK_BYTES);
    a summaries-only sweep cuts its chunks the same way (:mod:`musclepipe.pipeline.chunks`)."""
    blocks = CHUNK_BYTES // max(1, lanes.LANES * n_columns * n_samples * 8)
    return lanes.LANES * max(1, blocks)


def _check_specs(specs: object) -> list[RunSpec]:
    if isinstance(specs, (str, bytes, Mapping)) or not hasattr(specs, "__iter__"):
        raise InputError(f"specs {type(specs).__name__} is not a sequence of RunSpec")
    out = list(specs)  # type: ignore[call-overload]
    for i, s in enumerate(out):
        if not isinstance(s, RunSpec):
            raise InputError(f"specs[{i}] {type(s).__name__} is not a RunSpec")
    return out


def simulate_batch(model: int, specs: Sequence[RunSpec], duration: float | None = None, *,
                   twitch: bool = False, end: End | None = None,
                   reflex_phase: ReflexPhase = ReflexPhase.PRODUCT,
                   substeps: int | None = None, columns: Sequence[str] | None = None,
                   relations: Relations | str | None = None, excitation: object = None,
                   options: SimOptions | None = None) -> list[BatchResult]:
    """Simulate many loads/parameter sets/frequencies of one model, LANES runs at a time.

    Options as :func:`simulate` (every run of the call has the same excitation).  Runs are grouped by ``filter_period`` and ``filter_taps`` (a
    kernel call's runs share the sample clock), ordered by frequency and step counts within a
    group (results come back in the order of ``specs``) and advanced together by
    :func:`musclepipe.numerics.lanes.run_lanes`; a run's numbers do not depend on its neighbours (the
    tests compare every run with the same run alone, bit for bit).  A run that diverges comes
    back with ``frame=None`` and its error; the others are unaffected.  Bad input in any spec,
    or results that would not all fit in the memory budget (every frame is kept until the call
    returns; the kernel calls themselves are chunked by :data:`CHUNK_BYTES`), raises
    :class:`InputError` before anything runs.
    """
    opts = options_of(options, duration=duration, twitch=twitch, end=end, reflex_phase=reflex_phase,
                      substeps=substeps, columns=columns, relations=relations, excitation=excitation)
    setup, specs, params = prepare_batch(model, specs, opts)
    columns = opts.columns
    results: list[BatchResult | None] = [None] * len(specs)
    # every result is kept until the call returns: all of them must fit, with one call's work
    for part, out, status, fail, nsub, _ in kernel_calls(setup, specs, params, opts.substeps, columns, keep_all=True):
        for j, i in enumerate(part):
            if status[j] == kernel.STATUS_OK:
                frame = _frame(setup, specs[i], params[i], out[j], int(nsub[j]), columns)
                results[i] = BatchResult(specs[i], frame)
            else:
                results[i] = BatchResult(specs[i], None, diverged_message(setup, specs[i], float(fail[j]),
                                                                          int(nsub[j])))
    return results  # type: ignore[return-value]


def prepare_batch(model, specs, opts: SimOptions):
    """:func:`simulate_batch`'s checks of its input: (setup, normalised specs, their resolved
    parameters); bad input raises :class:`InputError` before anything runs."""
    setup = _setup(model, opts)
    specs = [_normalised(s, setup.relations) for s in _check_specs(specs)]
    return setup, specs, [resolve(s.overrides, setup.activation) for s in specs]


def kernel_calls(setup: _Setup, specs: list[RunSpec], params: list[dict], substeps, columns: tuple[str, ...],
                 last_columns: tuple[str, ...] = (), *, keep_all: bool = False):
    """The kernel calls of a batch (:func:`simulate_batch`'s grouping and chunking), one
    (spec indices, out, status, fail_time, substeps, last) per call.  keep_all: the caller keeps
    every call's output until the end (the memory check counts all of them; else one call's)."""
    groups: dict[tuple[float, float], list[int]] = {}
    for i, p in enumerate(params):
        groups.setdefault((p["filter_period"], p["filter_taps"]), []).append(i)
    sizes = {key: _n_samples(setup.duration, key[0]) for key in groups}
    if keep_all:
        samples = sum(len(idx) * float(sizes[key]) for key, idx in groups.items())
    else:
        samples = max((min(len(idx), chunk_runs(sizes[key], len(columns))) * float(sizes[key])
                       for key, idx in groups.items()), default=0.0)
    limits.check_memory(f"{len(specs)} runs of {setup.duration:g} s", len(columns), samples,
                        max((taps for _, taps in groups), default=1.0),
                        hint="pass fewer columns or runs per call, or a shorter duration")
    for key, idx in groups.items():
        # runs with the same stimulus train and step counts side by side: their fine windows
        # coincide, so no lane waits through another's finer steps
        idx = sorted(idx, key=lambda i: (specs[i].frequency, auto_substeps(params[i]), fine_window(params[i])))
        n = sizes[key]
        size = chunk_runs(n, len(columns))
        for a in range(0, len(idx), size):
            part = idx[a:a + size]
            yield (part, *_kernel_call(setup, [specs[i] for i in part], [params[i] for i in part], substeps, n,
                                       columns, last_columns))
