"""Parameters as plain data: name, value, unit and where the thesis takes it from.

Every parameter of the simulator is one :class:`Parameter` row of the ``THESIS`` set (SI units
inside the code, the unit is part of the row).  The names are a public contract: they are what
``musclepipe run --set NAME=VALUE``, the sweep configs and ``simulate(overrides=...)`` accept.
Section numbers refer to Zeren (2007).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

from musclepipe.errors import InputError
from musclepipe.model import units
from musclepipe.model.validate import check_mapping, check_real


@dataclass(frozen=True)
class Parameter:
    name: str
    value: float
    unit: str
    source: str
    description: str
    positive: bool = False  # must be > 0 (masses, stiffnesses of bodies that divide)
    nonnegative: bool = False
    integer: bool = False
    #: (low, high) in ``unit`` within which a bare number is taken as meant; None: the unit's
    #: range in :data:`PLAUSIBLE_BY_UNIT` (or none).  Outside it a bare number is warned about
    #: (:func:`musclepipe.model.units.implausible`): ``pe_rest_length=30`` is 30 m.
    plausible_range: tuple[float, float] | None = None

    @property
    def plausible(self) -> tuple[float, float] | None:
        return self.plausible_range or PLAUSIBLE_BY_UNIT.get(self.unit)


#: Plausible bare values per unit for a muscle of this model's scale (a rat's, §4.3.1: 20 g, 4 cm):
#: a length is under 1 m, a stiffness 1 N/m - 10 MN/m (1 N/m is softer than a rubber band), a mass
#: under 10 kg, a time under 100 s.  They only decide when to warn; nothing is refused by them.
PLAUSIBLE_BY_UNIT: Mapping[str, tuple[float, float]] = MappingProxyType({
    "m": (1e-5, 1.0),
    "kg": (1e-4, 10.0),
    "N/m": (1.0, 1e7),
    "N*s/m": (1e-3, 1e5),
    "s": (1e-6, 100.0),
})

_P = Parameter

#: The thesis's parameter set (§4.3.1, §4.3.2, docs/spec.md §1-§7).
THESIS: tuple[Parameter, ...] = (
    # --- muscle mechanics (§4.3.1, Hill model type B) ---
    _P("muscle_mass", 0.020, "kg", "§4.3.1 [33]", "total muscle mass, split equally between Body1 and Body2", positive=True),
    _P("load_mass", 0.030, "kg", "§4.3.2.2 [34]", "Body3 (bone / load) mass", positive=True),
    _P("se_stiffness", 1500.0, "N/m", "§4.3.1", "stiffness of each tendon (serial elastic element)", nonnegative=True),
    _P("se_rest_length", 0.005, "m", "§4.3.1", "rest (and initial) length of each tendon", positive=True),
    _P("pe_stiffness", 196.0, "N/m", "§4.3.1 [33]", "parallel elastic element stiffness", nonnegative=True),
    _P("pe_damping", 49.0, "N*s/m", "§4.3.1 [33]", "damper in parallel with the CE", nonnegative=True),
    _P("pe_rest_length", 0.040, "m", "§4.3.1 [34]", "natural length of the PE spring (30 mm in Figs 5.5-5.6)", nonnegative=True),
    _P("ce_initial_length", 0.040, "m", "§4.3.1", "CE length at t = 0 (distance Body1-Body2)", positive=True),
    _P("ce_optimal_length", 0.040, "m", "§4.3.2.3 [41]", "Lo: optimal CE length, normaliser of the force-length relation", positive=True),
    # --- contractile element drive (§4.3.1 eq. 4.1, docs/spec.md §2) ---
    _P("newtons_per_gram", 0.01, "N/g", "docs/spec.md §2 (finding)", "gain from twitch grams to newtons (9.81e-3 makes Table 5.1 1.9 % low)"),
    _P("twitch_a1", 48144.0, "g", "eq. 4.1 [13]", "amplitude of the first twitch exponential"),
    _P("twitch_tau1", 0.0326, "s", "eq. 4.1 [13]", "time constant of the first twitch exponential", positive=True),
    _P("twitch_a2", 45845.0, "g", "eq. 4.1 [13]", "amplitude of the second (subtracted) twitch exponential"),
    _P("twitch_tau2", 0.034, "s", "eq. 4.1 [13]", "time constant of the second twitch exponential", positive=True),
    # --- the twitch as a whole (eq. 4.1; named options, 1 = the thesis's twitch, bit for bit) ---
    _P("twitch_time_scale", 1.0, "1", "eq. 4.1 (option)", "factor on both twitch time constants: the whole twitch "
       "slower (> 1) or faster, its shape kept", positive=True),
    _P("twitch_amplitude_scale", 1.0, "1", "eq. 4.1 (option)", "factor on both twitch amplitudes: the whole twitch "
       "larger (> 1) or smaller, its time course kept", positive=True),
    # --- velocity filter (§4.3.2.2, Appendix A-C) ---
    _P("filter_taps", 500.0, "1", "Appendix B", "taps of the equal-weight moving average on the CE velocity", positive=True, integer=True),
    _P("filter_period", 1e-4, "s", "Appendix C", "zero-order-hold sample period (also the output sample period)", positive=True,
       plausible_range=(1e-6, 1e-2)),
    # --- quick release (§4.3.9) ---
    _P("release_time", 1.0, "s", "§4.3.9", "Model 9: Body3 is held until this time, then released", nonnegative=True),
    # --- muscle spindle (§4.3.2.5, docs/spec.md §6) ---
    _P("spindle_tissue_stiffness", 20000.0, "N/m", "§4.3.2.5", "each connective-tissue spring (Bs, Bs3)", positive=True),
    _P("spindle_tissue_rest_length", 0.015, "m", "§4.3.2.5", "natural length of each connective-tissue spring", nonnegative=True),
    _P("spindle_pe_stiffness", 10.0, "N/m", "§4.3.2.5 [13]", "pole region spring (Bs1)", nonnegative=True),
    _P("spindle_pe_damping", 5.0, "N*s/m", "§4.3.2.5 [13]", "pole region damper (Bs1); 0 makes the chain algebraic", nonnegative=True),
    _P("spindle_pe_rest_length", 0.001, "m", "§4.3.2.5", "pole spring slack length (1/8 of 8 mm; the other reading is 0.008)", nonnegative=True),
    _P("spindle_pe_initial_length", 0.008, "m", "§4.3.2.5", "pole region length at t = 0", nonnegative=True),
    _P("spindle_se_stiffness", 35.0, "N/m", "§4.3.2.5 [13]", "nuclear-bag sensory region spring (Bs2)", positive=True),
    _P("spindle_se_rest_length", 0.00025, "m", "§4.3.2.5", "sensory spring slack length (1/8 of 2 mm; the other reading is 0.002)", nonnegative=True),
    _P("spindle_se_stop_length", 0.00025, "m", "§4.3.2.8", "Model 8 hard stop: shortest spindle SE length (2 mm - 1.75 mm)", nonnegative=True),
    # --- stretch reflex (§4.3.2.7 eq. 4.3, Prochazka & Gorassini 1998) ---
    _P("reflex_velocity_gain", 4.3, "Hz/(mm/s)^exp", "eq. 4.3 [39]", "Ia gain on the spindle SE stretch velocity (mm/s) to the power below"),
    _P("reflex_velocity_exponent", 0.6, "1", "eq. 4.3 [39]", "exponent on the stretch velocity", nonnegative=True),
    _P("reflex_length_gain", 2.0, "Hz/mm", "eq. 4.3 [39]", "Ia gain on the spindle SE displacement d (mm)"),
    _P("reflex_mean_rate", 0.0, "Hz", "§4.3.2.7", "mean Ia rate (80 in [39], taken as 0 by the thesis)"),
    _P("reflex_reference_length", 0.002, "m", "§4.3.2.7", "spindle SE length at which d = 0 (its initial length)", nonnegative=True),
)

def tetanic_mean_force(values: Mapping[str, float], frequency: float) -> float:
    """Mean CE force (N) over one period of the thesis's tetanus at ``frequency`` (Hz) with fv = fl
    = 1: the twitch h(tau) restarts at every stimulus (§4.3.1 eq. 4.1, docs/spec.md §2), so the mean is
    gain f integral_0^(1/f) h = gain f [a1 tau1 (1 - exp(-1/(f tau1))) - a2 tau2 (1 - exp(-1/(f tau2)))]."""
    f = frequency
    a1, t1, a2, t2 = (values[k] for k in ("twitch_a1", "twitch_tau1", "twitch_a2", "twitch_tau2"))
    return values["newtons_per_gram"] * f * (a1 * t1 * -math.expm1(-1.0 / (f * t1)) - a2 * t2 * -math.expm1(-1.0 / (f * t2)))


#: The excitation-driven activation (not in the thesis; used only by a run with an excitation,
#: :class:`musclepipe.model.protocols.Excitation`): da/dt = (u - a) (u / tau_act + (1 - u) / tau_deact),
#: the first-order form of He, Levine & Loeb (1991), CE force = a * ce_max_force * fv * fl.
#: Kept apart from THESIS so that a thesis run's parameters (and run id) are what they were.
ACTIVATION: tuple[Parameter, ...] = (
    _P("ce_max_force", round(tetanic_mean_force({p.name: p.value for p in THESIS}, 100.0), 2), "N",
       "eq. 4.1 at 100 Hz (tetanic_mean_force)",
       "CE force at full activation (fv = fl = 1): the mean CE force of the thesis's 100 Hz tetanus", nonnegative=True,
       plausible_range=(0.01, 1e3)),
    _P("activation_time_constant", 0.015, "s", "OpenSim Thelen2003Muscle default",
       "tau_act: time constant of activation (u = 1)", positive=True),
    _P("deactivation_time_constant", 0.05, "s", "OpenSim Thelen2003Muscle default",
       "tau_deact: time constant of deactivation (u = 0)", positive=True),
)

BY_NAME: Mapping[str, Parameter] = MappingProxyType({p.name: p for p in (*THESIS, *ACTIVATION)})

#: The twitch of eq. 4.1 varied as a whole: each factor and the constants it multiplies.  The
#: twitch h(t) = a1 e^(-t/tau1) - a2 e^(-t/tau2) is a near-cancelling difference, so varying tau1
#: or a1 alone reshapes it (its per-period mean changes sign within +-20 %); a factor on both
#: keeps its shape.  :func:`resolve` folds the factors in, so a resolved set's ``twitch_tau1`` ...
#: are the constants the kernel uses, and the factors are recorded beside them.
TWITCH_SCALES: Mapping[str, tuple[str, str]] = MappingProxyType({
    "twitch_time_scale": ("twitch_tau1", "twitch_tau2"),
    "twitch_amplitude_scale": ("twitch_a1", "twitch_a2"),
})
#: Parameters beyond the thesis's set (named options): each enters a run's content address
#: (:func:`addressed`) only where it differs from its default, so every run of the thesis's set
#: keeps the id it had before the option existed.
OPTIONS = frozenset(TWITCH_SCALES)


def check_number(label: str, raw: object, unit: str, positive: bool = False, nonnegative: bool = False,
                 integer: bool = False) -> float:
    """A finite float from user input, or an :class:`InputError` naming ``label`` and the value
    (:func:`musclepipe.model.validate.check_real`)."""
    return check_real(label, raw, unit, positive=positive, nonnegative=nonnegative, integer=integer)


def _check_value(p: Parameter, raw: object) -> float:
    """A bare number in the parameter's unit, or text with a unit (``'30mm'``) converted to it."""
    label = f"parameter {p.name}="
    value = units.convert(label, raw, p.unit) if units.has_unit(raw) else raw  # type: ignore[arg-type]
    return check_number(label, value, p.unit, p.positive, p.nonnegative, p.integer)


def check_value(name: str, raw: object) -> float:
    """The value of parameter ``name`` from user input (a bare number or ``'30mm'``)."""
    if name not in BY_NAME:
        raise unknown_name_error(name)
    return _check_value(BY_NAME[name], raw)


def implausible(name: str, raw: object) -> str | None:
    """One line if ``raw`` (a bare number, or one with a unit) is outside parameter ``name``'s
    plausible range -- a bare one probably typed in another unit -- else None
    (:func:`musclepipe.model.units.implausible`)."""
    p = BY_NAME[name]
    typed = str(raw).strip() if units.has_unit(raw) else None
    return units.implausible(name, _check_value(p, raw), p.unit, p.plausible, typed)


def unknown_name_error(name: str) -> InputError:
    close = difflib.get_close_matches(name, BY_NAME.keys(), n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(close)}?" if close else "; `musclepipe params` lists them"
    return InputError(f"unknown parameter {name!r}{hint}")


def resolve(overrides: Mapping[str, object] | None = None, activation: bool = False) -> dict[str, float]:
    """Thesis values with ``overrides`` applied and validated (one clear error per bad entry),
    the twitch factors (:data:`TWITCH_SCALES`) folded into the twitch constants: with
    ``twitch_time_scale = s`` the set's ``twitch_tau1`` is s times the given (or thesis) tau1.
    With ``activation`` (a run with an excitation) the :data:`ACTIVATION` parameters too, which
    are otherwise present only when overridden.
    Give it overrides, not a resolved set: the factors of a resolved set would apply twice."""
    values = {p.name: p.value for p in (*THESIS, *ACTIVATION)} if activation else {p.name: p.value for p in THESIS}
    for name, raw in check_mapping("overrides", overrides).items():
        if name not in BY_NAME:
            raise unknown_name_error(name)
        values[name] = _check_value(BY_NAME[name], raw)
    for factor, names in TWITCH_SCALES.items():
        if values[factor] != 1.0:  # 1: the constants untouched, the thesis's bits
            for n in names:
                values[n] = values[n] * values[factor]
    return values


def addressed(values: Mapping[str, float]) -> dict[str, float]:
    """The part of a resolved set that names a run (its content address): every parameter but
    the options (:data:`OPTIONS`) at their default."""
    return {k: v for k, v in values.items() if not (k in OPTIONS and v == BY_NAME[k].value)}
