"""The kernel's per-state code, written out from the declarations of
:mod:`musclepipe.numerics.layout` (:data:`~musclepipe.numerics.layout.STATES`,
:data:`~musclepipe.numerics.layout.CONSTS`) so that no list of states or constants is kept by
hand: the RK4 stage and the combination of the four stages, the loads and stores of lane rows,
the initial state, the divergence checksum, and the loaders of :class:`Consts`.

Each is a small function generated as source text, compiled by numba and inlined
(``forceinline``) into the cached kernels that call it: the machine code is that of the
hand-written lines it replaces, one line per state.  A state of a compile-time part
(:class:`~musclepipe.numerics.layout.Parts`, ``StateVar.part``) gets its lines under
``if len(parts.<part>) > 0``, which numba removes from models without the part.  Generated
source has no file, so these are not cached on disk themselves; :mod:`musclepipe.numerics.jitcache`
clears the kernels' cache when the declarations change.
"""

from __future__ import annotations

import re

from numba import njit

from musclepipe.numerics.layout import (
    CONST_SOURCE,
    ENERGY,
    MECH,
    NC,
    PARAMETERS,
    ROW,
    STATE,
    STATES,
    C0,
    Consts,
    Mech,
    Rates,
)
from musclepipe.numerics.working import at

_NS = {"Consts": Consts, "Mech": Mech, "Rates": Rates, "at": at}
_BY_NAME = {v.name: v for v in STATES}
_PD = "PD"  # the matrix of a source 0 (parameters) / 1 (derived constants)


def compile_source(name: str, args: str, body: list[str], names: dict | None = None):
    """A compiled, inlined ``def name(args): body`` (the lines indented here); ``names``: what
    the body refers to beside :class:`Consts`, :data:`Mech`, :data:`Rates` and ``at``."""
    src = f"def {name}({args}):\n" + "".join(f"    {line}\n" for line in body)
    ns = {**_NS, **(names or {})}
    exec(src, ns)  # noqa: S102 -- source written from the declarations above, nothing else
    fn = njit(error_model="numpy", forceinline=True)(ns[name])
    fn.source = src  # what was compiled (tests and readers)
    return fn


def _guard(var, line: str, energy_t: bool = False) -> list[str]:
    """``line`` under the conditions of state var: its part present (and, for an energy term
    when ``energy_t``, the energy states integrated)."""
    conds = [f"len(parts.{var.part}) > 0"] if var.part else []
    if energy_t and var.energy:
        conds.insert(0, "len(energy_t) > 0")
    return [f"if {' and '.join(conds)}:", f"    {line}"] if conds else [line]


def _when(var, expr: str, otherwise: str) -> str:
    """``expr`` for a state of every model, else ``expr`` if var's part is present, ``otherwise`` if not."""
    return f"({expr} if len(parts.{var.part}) > 0 else {otherwise})" if var.part else expr


#: Run j's constants from the parameter matrix P and the derived constants D.
consts_of = compile_source("consts_of", "P, D, j", [
    f"return Consts({', '.join(f'{_PD[s]}[{r}, j]' for s, r, _ in CONST_SOURCE)})"])
#: Lane j's constants from the lanes' working array W (rows C0 ...).
lane_consts = compile_source("lane_consts", "W, j", [
    f"return Consts({', '.join(f'W[at({C0 + i}, j)]' for i in range(NC))})"])

#: Lane j's :data:`Mech` from its rows of W (the one builder of the state from the lanes).
mech_of = compile_source("mech_of", "W, j", [
    f"return Mech({', '.join(f'W[at({getattr(ROW, n)}, j)]' for n in MECH)})"])

#: The energy terms of lane j (a tuple in STATE order).
energy_rows = compile_source("energy_rows", "W, j", [
    f"return ({''.join(f'W[at({getattr(ROW, n)}, j)], ' for n in ENERGY)})"])

#: The RK4 stage state s + h k (k: :data:`Rates`); a state of an absent part stays as it is.
stage = compile_source("stage", "s, h, k, parts", [
    "return Mech(" + ", ".join(_when(_BY_NAME[n], f"s.{n} + h * k.{n}", f"s.{n}") for n in MECH) + ")"])

#: The increments hs/6 (k1 + 2 k2 + 2 k3 + k4) of every state (0 for an absent part's) and, last,
#: whether any stage left the held fl piece.
combine = compile_source("combine", "hs, k1, k2, k3, k4, parts", [
    "w = hs / 6.0",
    "return (" + "".join(_when(v, f"w * (k1.{v.name} + 2.0 * k2.{v.name} + 2.0 * k3.{v.name} + k4.{v.name})", "0.0")
                         + ", " for v in STATES) + "max(max(k1.left, k2.left), max(k3.left, k4.left)))"])

#: Lane j's rows += the increments d (:func:`combine`'s), for the states the model has; the
#: energy terms only if ``energy_t`` is ON (:data:`musclepipe.numerics.kernel.ON`).
add_increments = compile_source("add_increments", "W, j, d, parts, energy_t", [
    line for i, v in enumerate(STATES) for line in _guard(v, f"W[at({getattr(ROW, v.name)}, j)] += d[{i}]", True)]
    + ["return"])

#: s + d for the states of :data:`Mech` (d: :func:`combine`'s increments).
mech_plus = compile_source("mech_plus", "s, d", [
    f"return Mech({', '.join(f's.{n} + d[{i}]' for i, n in enumerate(MECH))})"])

#: The energy terms e (:func:`energy_rows`) + their increments in d.
energy_plus = compile_source("energy_plus", "e, d", [
    f"return ({''.join(f'e[{i}] + d[{len(MECH) + i}], ' for i in range(len(ENERGY)))})"])

#: Lane j's rows := the state s (:data:`Mech`) and the energy terms e.
store = compile_source("store", "W, j, s, e", [f"W[at({getattr(ROW, n)}, j)] = s.{n}" for n in MECH]
                       + [f"W[at({getattr(ROW, n)}, j)] = e[{i}]" for i, n in enumerate(ENERGY)] + ["return"])


#: Lane j's state rows and twitch exponentials copied to its saved rows (what
#: :func:`musclepipe.numerics.lane_paths.exact_interval` restores from), one line per row: a loop
#: over them with a run-time count is compiled to gathers and scatters.
save_lane = compile_source("save_lane", "W, j", [
    f"W[at({getattr(ROW, f'saved_{n}')}, j)] = W[at({getattr(ROW, n)}, j)]" for n in (*STATE, "e1", "e2")] + ["return"])


def _saved_rows() -> list[str]:
    lines = ["n = 0"]
    for i, n in enumerate(MECH):
        v = _BY_NAME[n]
        lines.append(f"n = {i + 1}" if not v.part else f"n = {i + 1} if len(parts.{v.part}) > 0 else n")
    return [*lines, "return n"]


#: How many leading state rows the RK4 steps change in a model with these parts, without the
#: energy terms: up to its last present state of :data:`Mech` (a compile-time constant).
mech_rows = compile_source("mech_rows", "parts", _saved_rows())


def _sum(terms: list[str]) -> str:
    """((t0 + t1) + t2) + ...: the order of the checksum, left to right in STATE order."""
    out = terms[0]
    for t in terms[1:]:
        out = f"({out} + {t})"
    return out


#: The sum of lane j's states: not finite once any state is (the divergence check).
checksum = compile_source("checksum", "W, j", [
    f"return {_sum([f'W[at({getattr(ROW, v.name)}, j)]' for v in STATES])}"])


def _initial(expr: str) -> str:
    return re.sub(r"[A-Za-z_]\w*", lambda m: f"P[{PARAMETERS.index(m.group())}, j]", expr)


#: Run j's initial :data:`Mech` from the parameter matrix P (``StateVar.initial``).
initial_mech = compile_source("initial_mech", "P, j", [
    f"return Mech({', '.join(_initial(_BY_NAME[n].initial) for n in MECH)})"])
