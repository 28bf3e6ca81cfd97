"""The compiled kernel's layout, declared once (docs/spec.md §1-§7).

Every index the kernel uses is derived here from a declaration: the per-run parameter slots
(:data:`PAR`), the integrated state (:data:`STATE`), the derived per-run constants (:data:`DER`),
the constants of the RK4 stages (:class:`Consts`, with where each comes from), the rows of the
lanes' working array (:data:`ROW`) and the output columns (:data:`COLUMNS`, with their SI name,
unit scale to the DataFrame and what they need).  The declarations are namedtuple instances of
ints: numba freezes global tuples into the machine code, so ``ROW.x1`` is a compile-time
constant and costs nothing over a hand-numbered literal.

Adding a part with its own state (``docs/extending.md``): declare the state in :data:`STATES`
(its part, whether it is an energy term, its initial value), its parameters in
:data:`PARAMETERS` (and :mod:`musclepipe.model.parameters`), its constants in :data:`CONSTS`;
the RK4 stages, the loads and stores of its lane rows, the saved copy and the divergence
checksum are written from these (:mod:`musclepipe.numerics.statecode`).  Its derivative is one
keyword of :data:`Rates` in :func:`musclepipe.numerics.kernel._rhs`, and an output column one
:data:`COLUMNS` entry.  numba's cache does not notice a change in this module alone;
:mod:`musclepipe.numerics.jitcache` clears the kernel's cache files when it changes.
"""

from __future__ import annotations

from collections import namedtuple
from typing import NamedTuple

import numpy as np


def _index(name: str, names) -> tuple:
    """A namedtuple instance whose field ``n`` is the position of ``n`` in names."""
    return namedtuple(name, names)(*range(len(names)))


#: Kernel order of the per-run parameter vector (names from :mod:`musclepipe.model.parameters`).
PARAMETERS = (
    "muscle_mass", "load_mass", "se_stiffness", "se_rest_length", "pe_stiffness", "pe_damping",
    "pe_rest_length", "ce_initial_length", "ce_optimal_length", "newtons_per_gram", "twitch_a1",
    "twitch_tau1", "twitch_a2", "twitch_tau2", "filter_taps", "filter_period", "release_time",
    "spindle_tissue_stiffness", "spindle_tissue_rest_length", "spindle_pe_stiffness",
    "spindle_pe_damping", "spindle_pe_rest_length", "spindle_pe_initial_length",
    "spindle_se_stiffness", "spindle_se_rest_length", "spindle_se_stop_length",
    "reflex_velocity_gain", "reflex_velocity_exponent", "reflex_length_gain", "reflex_mean_rate",
    "reflex_reference_length", "ce_max_force", "activation_time_constant", "deactivation_time_constant",
)
PAR = _index("Par", PARAMETERS)

class StateVar(NamedTuple):
    """One integrated state, advanced by the RK4 steps (:mod:`musclepipe.numerics.statecode`
    writes every per-state line of the kernel from these): its name (``ST.<name>``, lane row
    ``ROW.<name>``, field of :data:`Mech` or of the energy terms); the compile-time part of
    :class:`Parts` that has it ("" every model; a state of an absent part is neither integrated
    nor stored); whether it is an energy term (integrated only when an energy column is kept,
    and not an input of the right-hand side); its value at t = 0, an expression of parameter
    names (:data:`PARAMETERS`)."""

    name: str
    part: str = ""
    energy: bool = False
    initial: str = "0.0"


#: The integrated state: positions and velocities of Body1-3, the spindle pole length, then the
#: work and dissipation terms integrated in the same RK4 steps (kernel.py's docstring).  The
#: energy terms come last: the leading states are :data:`Mech`, the input of the right-hand side.
STATES = (
    StateVar("x1", initial="se_rest_length"),
    StateVar("v1"),
    StateVar("x2", initial="se_rest_length + ce_initial_length"),
    StateVar("v2"),
    StateVar("x3", initial="2.0 * se_rest_length + ce_initial_length"),
    StateVar("v3"),
    StateVar("lp", "spindle", initial="spindle_pe_initial_length"),
    StateVar("act", "activation"),
    StateVar("work_ce", energy=True),
    StateVar("work_load", energy=True),
    StateVar("diss_pe", energy=True),
    StateVar("diss_pole", "spindle", energy=True),
)
STATE = tuple(v.name for v in STATES)
ST = _index("St", STATE)
NSTATE = len(STATE)
#: The states the right-hand side reads (every one but the energy terms), in STATE order.
MECH = tuple(v.name for v in STATES if not v.energy)
NMECH = len(MECH)
#: The energy terms, in STATE order.
ENERGY = tuple(v.name for v in STATES if v.energy)
#: The state one RK4 step advances (the work terms are its increments' tail).
Mech = namedtuple("Mech", MECH)
#: The derivatives of the states, in STATE order, and (last) whether a stage left the held fl piece.
Rates = namedtuple("Rates", (*STATE, "left"))
if STATE[:NMECH] != MECH:
    raise AssertionError("the energy terms must follow the other states in STATES")

#: Derived per-run constants computed once in the prologue (rows of ``D``): inverse masses and
#: Lo, the RK4 step hs (and the fine step hsf) with the twitch decays q = exp(-h / (2 tau)) per
#: half step, half the tissue stiffness and the chain compliance, the inverse (de)activation time
#: constants.
DERIVED = ("inv_m", "inv_ml", "inv_lo", "q1", "q2", "hs", "kt2", "csp", "q1f", "q2f", "hsf", "inv_tact", "inv_tdeact")
DER = _index("Der", DERIVED)
ND = len(DERIVED)

#: The constants of the RK4 stages: (field, "P" parameter or "D" derived, its name).  They travel
#: as one :class:`Consts` of scalars, so the step loop holds them in registers.
CONSTS = (
    ("gain", "P", "newtons_per_gram"), ("kpe", "P", "pe_stiffness"), ("pe0", "P", "pe_rest_length"),
    ("b", "P", "pe_damping"), ("kse", "P", "se_stiffness"), ("se0", "P", "se_rest_length"),
    ("inv_m", "D", "inv_m"), ("inv_ml", "D", "inv_ml"), ("inv_lo", "D", "inv_lo"),
    ("a1", "P", "twitch_a1"), ("a2", "P", "twitch_a2"), ("bp", "P", "spindle_pe_damping"),
    ("kt2", "D", "kt2"), ("csp", "D", "csp"), ("kss", "P", "spindle_se_stiffness"),
    ("kp", "P", "spindle_pe_stiffness"), ("lp0", "P", "spindle_pe_rest_length"),
    ("ls0", "P", "spindle_se_rest_length"), ("lstop", "P", "spindle_se_stop_length"),
    ("lt0", "P", "spindle_tissue_rest_length"), ("mm", "P", "muscle_mass"), ("ml", "P", "load_mass"),
    ("fmax", "P", "ce_max_force"), ("iact", "D", "inv_tact"), ("ideact", "D", "inv_tdeact"),
)
Consts = namedtuple("Consts", [name for name, _, _ in CONSTS])
NC = len(CONSTS)


class Parts(NamedTuple):
    """A model's parts as the kernel sees them.  fl, spindle and activation (the excitation-driven
    CE, in place of the twitch) are compile-time parts (``()`` absent, ``(1,)`` present: the
    tuple's length is part of its type, so a model's kernel has no code for parts it lacks); the
    others are run-time booleans (kernel.py's docstring)."""

    fl: tuple
    spindle: tuple
    fv: bool
    stop: bool
    reflex: bool
    activation: tuple = ()


class Protocol(NamedTuple):
    """The kernel's protocol: end condition code (``END_*`` of musclepipe.numerics.parts), a
    single twitch, the integrated reflex phase."""

    end_mode: int
    single_twitch: bool
    integrated_phase: bool


class Runs(NamedTuple):
    """Per-run arrays (R,) of a kernel call: load ef (N), base frequency (Hz), RK4 steps per
    interval, steps in the first ``fine`` intervals after a stimulus; the sample hits; the
    excitation's nodes (R, K): times (s) and levels, exc_n (R,) of them in use
    (:class:`musclepipe.model.protocols.Excitation`; read only with the activation part)."""

    load: np.ndarray
    frequency: np.ndarray
    n_sub: np.ndarray
    n_fine: np.ndarray
    fine: np.ndarray
    n_samples: int
    exc_t: np.ndarray
    exc_u: np.ndarray
    exc_n: np.ndarray


class Output(NamedTuple):
    """What a kernel call writes: the kept kernel columns and their unit scales, out (R,
    len(cols), n_samples), and per run its status and the time it diverged.  stop: one int64
    the caller sets non-zero from another thread to end the call at the next sample hit (a
    signal, :mod:`musclepipe.numerics.watch`); the runs' status is then STATUS_STOPPED.
    last_cols, last_scale, last (R, len(last_cols)): columns of which only the last sample is
    kept (a summary reads the energy terms and the stimulus count there only), written once
    per run instead of every sample; empty for a frame."""

    cols: np.ndarray
    scale: np.ndarray
    out: np.ndarray
    status: np.ndarray
    fail_time: np.ndarray
    stop: np.ndarray
    last_cols: np.ndarray
    last_scale: np.ndarray
    last: np.ndarray


class Span(NamedTuple):
    """The sample hits a kernel call computes, ``k_begin <= k < k_end`` of the runs'
    ``runs.n_samples``, and where the runs' state is kept between calls, so that a caller can
    compute one run in slices and resume it (:mod:`musclepipe.numerics.sliced`):

    * W: the lanes' working array (:func:`musclepipe.numerics.working.working_length` entries),
      owned by the caller; a call with ``k_begin == 0`` sets it up, a later one (a single block
      of at most LANES runs) goes on from what the call before left there;
    * ring: int64 (1,), the filter rings' current slot, likewise kept between calls.

    ``out`` (:class:`Output`) then holds the samples of this span only, (R, len(cols),
    k_end - k_begin); a whole run is ``Span(0, n_samples, ...)``."""

    k_begin: int
    k_end: int
    W: np.ndarray
    ring: np.ndarray


class Geometry(NamedTuple):
    """Where the run-time sized parts of W lie: field f of fl piece q is row
    ``fl0 + f * fl_stride + q``, field f of fv node q row ``fv0 + f * fv_stride + q``."""

    fl0: int
    fl_stride: int
    fv0: int
    fv_stride: int


class Column(NamedTuple):
    """An output column: DataFrame name, kernel (SI) name, scale from SI to the frame's unit, the
    lane row that holds it at a sample hit ("" when computed), whether it needs the energy
    states, whether it is NaN without a spindle, and whether it is NaN without the activation
    part (and left out of a run's default columns then)."""

    name: str
    si_name: str
    scale: float
    row: str = ""
    energy: bool = False
    spindle: bool = False
    activation: bool = False


COLUMNS = (
    Column("total_length_mm", "total_length_m", 1e3, "x3"),
    Column("ce_length_mm", "ce_length_m", 1e3),
    Column("ce_velocity_cm_s", "ce_velocity_m_s", 1e2, "vce"),
    Column("ce_velocity_filtered_cm_s", "ce_velocity_filtered_m_s", 1e2, "vf"),
    Column("se_force_N", "se_force_N", 1.0),
    Column("se_left_force_N", "se_left_force_N", 1.0),
    Column("ce_force_N", "ce_force_N", 1.0),
    Column("fv_factor", "fv_factor", 1.0, "fvh"),
    Column("fl_factor", "fl_factor", 1.0),
    Column("spindle_se_length_mm", "spindle_se_length_m", 1e3, "ls", spindle=True),
    Column("spindle_force_N", "spindle_force_N", 1.0, "ts", spindle=True),
    Column("spindle_se_velocity_filtered_mm_s", "spindle_se_velocity_filtered_m_s", 1e3, "vsf", spindle=True),
    Column("ia_rate_hz", "ia_rate_hz", 1.0, "ia"),
    Column("stimulus_frequency_hz", "stimulus_frequency_hz", 1.0, "F"),
    Column("work_ce_J", "work_ce_J", 1.0, "work_ce", energy=True),
    Column("work_load_J", "work_load_J", 1.0, "work_load", energy=True),
    Column("dissipated_J", "dissipated_J", 1.0, energy=True),
    Column("stored_energy_change_J", "stored_energy_change_J", 1.0, energy=True),
    Column("stimulus_count", "stimulus_count", 1.0, "nstim"),
    Column("activation", "activation", 1.0, "act", activation=True),
)
#: The DataFrame names of the sample columns, in order (``time_s`` is always there too).
COLUMN_NAMES = tuple(c.name for c in COLUMNS)
COL = _index("Col", [c.si_name for c in COLUMNS])
NCOL = len(COLUMNS)

#: Parameters and derived constants the sample loop reads from lane rows of their own (and not
#: as :class:`Consts`): (row, "P" parameter or "D" derived, its name), copied into each lane by
#: :func:`musclepipe.numerics.lane_paths.load_lane`: the release time, the twitch time constants,
#: the usual and the fine RK4 step with their twitch decays, the reflex's gains.
LANE_COPIES = (
    ("trel", "P", "release_time"), ("t1", "P", "twitch_tau1"), ("t2", "P", "twitch_tau2"),
    ("hs", "D", "hs"), ("q1", "D", "q1"), ("q2", "D", "q2"), ("hsf", "D", "hsf"), ("q1f", "D", "q1f"),
    ("q2f", "D", "q2f"), ("rvg", "P", "reflex_velocity_gain"), ("rve", "P", "reflex_velocity_exponent"),
    ("rlg", "P", "reflex_length_gain"), ("rmr", "P", "reflex_mean_rate"), ("rref", "P", "reflex_reference_length"),
)

#: The rows of the lanes' working array W (musclepipe.numerics.lanes), LANES entries each: the
#: state with the twitch exponentials, the constants, then one row per per-lane quantity.
LANE_ROWS = (
    *STATE, "e1", "e2",
    *(f"c_{name}" for name, _, _ in CONSTS),
    # parameters and derived constants the sample loop reads
    *(name for name, _, _ in LANE_COPIES),
    # per run: step counts, fine window, base frequency, load, initial energy, its run index
    "nsub", "nfine", "fine", "f0", "ef", "e0", "run",
    # the sample loop's state: released, intervals since the last stimulus, stimuli, filter sums,
    # divergence (status, time, sample), held fv, free end, steps this interval, inner event
    "rel", "since", "nstim", "sumv", "sums", "stat", "fail", "failk", "fvh", "free", "nsk", "hasev",
    # the excitation held over the interval and the node the last hit found it on
    "exc", "exc_i",
    # the sample's quantities: CE velocity and the ring value it replaces, spindle SE velocity,
    # the ring value it replaces, SE length, tension, Ia rate, stimulus frequency, phases at the
    # interval's start and end, filtered velocities
    "vce", "oldv", "lsd", "olds", "ls", "ts", "ia", "F", "phia", "phie", "vf", "vsf",
    # this interval's step and twitch decays (0 / 1 for a lane on the event path)
    "ha", "qa", "qb",
    # fl's pieces and first and last node, fv's nodes (the tables lie after the filter rings)
    "fl_n", "fl_x0", "fl_xn", "fv_n",
    # fl at the sample hit (for the output), the held fl piece (musclepipe.numerics.parts.fl_segment)
    # and whether a stage left it
    "flv", "fl_a", "fl_k", "fl_o", "fl_cap", "fl_lo", "fl_d", "fl_start", "fl_end", "fl_left",
    # the held fv node pair and its range, and whether the filtered velocity left it
    "fv_x0", "fv_y0", "fv_x1", "fv_y1", "fv_lo", "fv_hi", "fv_bad",
    # a copy of the state rows the vector steps change, taken before them (with e1, e2)
    *(f"saved_{name}" for name in STATE), "saved_e1", "saved_e2",
)
ROW = _index("Row", LANE_ROWS)
#: The first row of the two filter rings (filter_taps rows each) that follow the named rows;
#: the fl and fv tables follow the rings (:class:`Geometry`).
NFIX = len(LANE_ROWS)
#: Rows of W holding the constants, in Consts order.
C0 = getattr(ROW, f"c_{CONSTS[0][0]}")


def _sources(entries, rows) -> np.ndarray:
    """(0 for P / 1 for D, its row there, the lane row) of each (field, source, name) entry."""
    return np.array([(0, getattr(PAR, n), r) if src == "P" else (1, getattr(DER, n), r)
                     for (_, src, n), r in zip(entries, rows)], dtype=np.int64)


#: (0 for P / 1 for D, row there, lane row) of each :data:`LANE_COPIES` entry.
COPY_SOURCE = _sources(LANE_COPIES, [getattr(ROW, name) for name, _, _ in LANE_COPIES])
#: (0 for P / 1 for D, row there, lane row) of each constant, in :class:`Consts` order.
CONST_SOURCE = _sources(CONSTS, range(C0, C0 + NC))
#: The lane row of each output column (-1: computed from the state, musclepipe.numerics.output).
ROW_OF = np.array([getattr(ROW, c.row) if c.row else -1 for c in COLUMNS], dtype=np.int64)
#: Whether each output column needs fl at the sample hit.
NEEDS_FL = np.array([c.si_name in ("ce_force_N", "fl_factor") for c in COLUMNS], dtype=np.bool_)
#: Whether each output column needs the energy states integrated.
NEEDS_ENERGY = np.array([c.energy for c in COLUMNS], dtype=np.bool_)
#: Whether each output column is NaN in a model without a spindle.
SPINDLE_ONLY = np.array([c.spindle for c in COLUMNS], dtype=np.bool_)
#: Whether each output column is NaN without the activation part.
ACTIVATION_ONLY = np.array([c.activation for c in COLUMNS], dtype=np.bool_)

#: fl pieces (musclepipe.numerics.tables): per piece its start ratio, (a, k, o, cap) of
#: w = min((r - a) k, cap) - o, lo and d of fl = lo + w d.
FL_FIELDS = _index("FlField", ("start", "a", "k", "o", "cap", "lo", "d"))
#: fv nodes: velocity (cm/s), factor, and where each node pair starts to apply.
FV_FIELDS = _index("FvField", ("x", "y", "start"))
