"""The reference solver's pieces (:mod:`musclepipe.numerics.reference`): the stimulus clock and
the right-hand side of one run in plain Python (docs/spec.md §1-§7; no kernel code)."""

from __future__ import annotations

import bisect
import math
from typing import Mapping

import numpy as np

from musclepipe.model.relations import Relations

#: Spindle node mass (kg): 0.002 g, §4.3.2.5.
SPINDLE_NODE_MASS = 2e-6

#: Relative tolerance for "this phase is an integer" / "this time is that time" (float noise of
#: f * k * dt on the 1e-4 s grid is ~1e-16 relative).
_TIE = 1e-9


def _round_phase(p: float) -> float:
    """A phase that is an integer up to float noise is that integer."""
    r = round(p)
    return float(r) if abs(p - r) <= _TIE * max(1.0, abs(p)) else p


def _sine_negative(p: float) -> bool:
    """sin(2 pi p) < 0, i.e. the fractional part of p is in (0.5, 1)."""
    return (p - math.floor(p)) > 0.5


class Clock:
    """The stimulus train (docs/spec.md §2, §7), one sample interval at a time."""

    def __init__(self, integrated: bool, single: bool):
        self.integrated = integrated
        self.single = single
        self.phase_end = 0.0  # phase at the end of the previous interval

    def at_hit(self, k: int, t: float, F: float) -> tuple[bool, float]:
        """(stimulus at this hit?, phase at the start of interval k)."""
        start = self.phase_end if self.integrated else _round_phase(F * t)
        if k == 0:
            return True, start
        if self.single:
            return False, start
        prev = self.phase_end
        arrived = prev == math.floor(prev)  # phase reached an integer at the end of last interval
        jumped = _sine_negative(prev) and not _sine_negative(start)
        return arrived or jumped, start

    def inside(self, t: float, t_end: float, F: float, start: float) -> list[float]:
        """Stimulus times strictly inside (t, t_end); remembers the phase at t_end.

        t_end must be the very float the next :meth:`at_hit` gets (k dt, not t + dt), so that
        an unchanged F gives the same product-form phase on both sides of the hit."""
        if self.integrated:
            end = _round_phase(start + F * (t_end - t))
        else:
            end = _round_phase(F * t_end)
        self.phase_end = end
        times = []
        if self.single:
            return times
        n = math.floor(start) + 1
        while n < end:
            times.append(t + (n - start) / F if self.integrated else n / F)
            n += 1
        return times


class RunModel:
    """Right-hand side and derived quantities of one run (plain floats, no kernel code)."""

    def __init__(self, p: Mapping[str, float], f: int, load: float, fv_on: bool, fl_on: bool,
                 spindle: str | None, stop: bool, node_mass: float, relations: Relations, activation: bool = False):
        self.p = p
        self.activation = activation  # an excitation drives the CE: the activation state is y[-1]
        self.f = f
        self.load = float(load)
        self.fv_on, self.fl_on = fv_on, fl_on
        self.spindle = spindle  # None, "massless" or "massive"
        self.stop = stop
        self.mb = 0.5 * p["muscle_mass"]
        self.m3 = p["load_mass"]
        self.mn = node_mass
        self.relations = relations
        self.flx, self.fly = relations.fl[f]
        kt = p["spindle_tissue_stiffness"]
        self.tissue_compliance = 2.0 / kt  # two tissue springs in series
        self.chain_compliance = 2.0 / kt + 1.0 / p["spindle_se_stiffness"]

    # --- initial state --------------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        p = self.p
        x1 = p["se_rest_length"]
        x2 = x1 + p["ce_initial_length"]
        x3 = x2 + p["se_rest_length"]
        y = [x1, 0.0, x2, 0.0, x3, 0.0]
        if self.spindle == "massless":
            y.append(p["spindle_pe_initial_length"])
        elif self.spindle == "massive":
            xa = x1 + p["spindle_tissue_rest_length"]
            xb = xa + p["spindle_pe_initial_length"]
            ls_init = p["ce_initial_length"] - 2.0 * p["spindle_tissue_rest_length"] - p["spindle_pe_initial_length"]
            xc = xb + ls_init  # the second tissue spring starts at its natural length
            y += [xa, 0.0, xb, 0.0, xc, 0.0]
        if self.activation:
            y.append(0.0)  # at rest
        return np.array(y, dtype=float)

    # --- relations ------------------------------------------------------------------------
    def fl(self, ratio: float) -> float:
        x, y = self.flx, self.fly
        if ratio < x[0] or ratio > x[-1]:
            return 0.0
        i = min(max(bisect.bisect_right(x, ratio) - 1, 0), len(x) - 2)
        return y[i] + (ratio - x[i]) * (y[i + 1] - y[i]) / (x[i + 1] - x[i])

    def fv(self, v_cm_s: float) -> float:
        return float(self.relations.fv_factor(self.f, v_cm_s)) if self.fv_on else 1.0

    def twitch(self, tau: float) -> float:
        p = self.p
        return p["twitch_a1"] * math.exp(-tau / p["twitch_tau1"]) - p["twitch_a2"] * math.exp(-tau / p["twitch_tau2"])

    # --- massless spindle chain (docs/spec.md §6) ---------------------------------------------------
    def chain(self, L: float, Ld: float, lp: float) -> tuple[float, float, float, float, float]:
        """(tension, d lp/dt, pole length, SE length, SE velocity) of the massless chain.

        Length balance L = 2 (lt0 + T/kt) + lp + ls with ls = ls0 + T/kss (free) or ls = lstop
        (Model 8, in contact with the stop); the pole carries T = kp (lp - lp0) + bp lp'.
        """
        p = self.p
        kp, bp, lp0 = p["spindle_pe_stiffness"], p["spindle_pe_damping"], p["spindle_pe_rest_length"]
        kss, ls0, lstop = p["spindle_se_stiffness"], p["spindle_se_rest_length"], p["spindle_se_stop_length"]
        room = L - 2.0 * p["spindle_tissue_rest_length"]  # length left for pole + SE + tissue stretch
        C, Ct = self.chain_compliance, self.tissue_compliance
        if bp > 0.0:
            T = (room - lp - ls0) / C
            ls = ls0 + T / kss
            if self.stop and ls < lstop:
                T = (room - lp - lstop) / Ct
                lpd = (T - kp * (lp - lp0)) / bp
                return T, lpd, lp, lstop, 0.0
            lpd = (T - kp * (lp - lp0)) / bp
            Td = (Ld - lpd) / C
            return T, lpd, lp, ls, Td / kss
        # no pole damping: T = kp (lp - lp0) closes the balance algebraically
        lpa = (room - ls0 + C * kp * lp0) / (1.0 + C * kp)
        T = kp * (lpa - lp0)
        ls = ls0 + T / kss
        if self.stop and ls < lstop:
            lpa = ((room - lstop) / Ct + kp * lp0) / (1.0 / Ct + kp)
            return kp * (lpa - lp0), 0.0, lpa, lstop, 0.0
        return T, 0.0, lpa, ls, kp * Ld / ((1.0 + C * kp) * kss)

    def massive_tensions(self, y) -> tuple[float, float, float, float]:
        """(tissue1, pole, SE, tissue2) tensions of the full chain (3 point masses)."""
        p = self.p
        x1, x2 = y[0], y[2]
        xa, va, xb, vb, xc = y[6], y[7], y[8], y[9], y[10]
        kt, lt0 = p["spindle_tissue_stiffness"], p["spindle_tissue_rest_length"]
        t1 = kt * (xa - x1 - lt0)
        tp = p["spindle_pe_stiffness"] * (xb - xa - p["spindle_pe_rest_length"]) + p["spindle_pe_damping"] * (vb - va)
        ts = p["spindle_se_stiffness"] * (xc - xb - p["spindle_se_rest_length"])
        t2 = kt * (x2 - xc - lt0)
        return t1, tp, ts, t2

    # --- right-hand side --------------------------------------------------------------------
    def make_rhs(self):
        p = self.p
        gain, kpe, pe0, bpe = p["newtons_per_gram"], p["pe_stiffness"], p["pe_rest_length"], p["pe_damping"]
        kse, se0, Lo = p["se_stiffness"], p["se_rest_length"], p["ce_optimal_length"]
        a1, t1, a2, t2 = p["twitch_a1"], p["twitch_tau1"], p["twitch_a2"], p["twitch_tau2"]
        mb, m3, mn, load = self.mb, self.m3, self.mn, self.load
        fl_on, spindle = self.fl_on, self.spindle
        fl, chain, tensions = self.fl, self.chain, self.massive_tensions
        activation = self.activation
        fmax = p.get("ce_max_force", 0.0)
        tact, tdeact = p.get("activation_time_constant", 1.0), p.get("deactivation_time_constant", 1.0)

        def rhs(t, y, tlast, fvh, free, u=0.0):
            s = y.tolist()
            x1, v1, x2, v2, x3, v3 = s[0], s[1], s[2], s[3], s[4], s[5]
            L = x2 - x1
            Ld = v2 - v1
            if activation:  # first-order activation dynamics (He, Levine & Loeb 1991)
                a = s[-1]
                tail = [(u - a) * (u / tact + (1.0 - u) / tdeact)]
                fce = fmax * a * fvh
            else:
                tail = []
                tau = t - tlast
                h = a1 * math.exp(-tau / t1) - a2 * math.exp(-tau / t2)
                fce = gain * h * fvh
            if fl_on:
                fce *= fl(L / Lo)
            muscle = fce + kpe * (L - pe0) + bpe * Ld  # pulls Body1 right, Body2 left
            left = kse * (x1 - se0)
            right = kse * (x3 - x2 - se0)
            if free:
                d3 = [v3, (load - right) / m3]
            else:
                d3 = [0.0, 0.0]
            if spindle is None:
                return [v1, (muscle - left) / mb, v2, (right - muscle) / mb] + d3 + tail
            if spindle == "massless":
                T, lpd, _, _, _ = chain(L, Ld, s[6])
                return [v1, (muscle + T - left) / mb, v2, (right - muscle - T) / mb] + d3 + [lpd] + tail
            ta, tp, ts, tb = tensions(s)
            return ([v1, (muscle + ta - left) / mb, v2, (right - muscle - tb) / mb] + d3
                    + [s[7], (tp - ta) / mn, s[9], (ts - tp) / mn, s[11], (tb - ts) / mn] + tail)

        return rhs

    def spindle_probe(self, y) -> tuple[float, float, float]:
        """(SE length, SE velocity, chain force on Body1) at state y; NaN, 0, 0 without spindle."""
        if self.spindle is None:
            return math.nan, 0.0, 0.0
        if self.spindle == "massless":
            T, _, _, ls, lsd = self.chain(y[2] - y[0], y[3] - y[1], y[6])
            return ls, lsd, T
        t1, _, _, _ = self.massive_tensions(y)
        return y[10] - y[8], y[11] - y[9], t1

    def reflex(self, ls: float, vs: float) -> float:
        """Ia rate (Hz) from the spindle SE length (m) and filtered SE velocity (m/s), docs/spec.md §7."""
        p = self.p
        d = (ls - p["reflex_reference_length"]) * 1e3
        v = vs * 1e3
        if d > 0.0 and v > 0.0:
            return p["reflex_velocity_gain"] * v ** p["reflex_velocity_exponent"] + p["reflex_length_gain"] * d + p["reflex_mean_rate"]
        if d > 0.0 and v < 0.0:
            return p["reflex_length_gain"] * d
        return 0.0
