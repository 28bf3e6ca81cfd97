"""An independent reference solver: plain Python right-hand side + scipy's adaptive integrators.

Purpose: check :func:`musclepipe.simulate` (the compiled fixed-step kernel) against a second
computation that shares none of its code.  Only the data are shared: parameter values
(:func:`musclepipe.model.parameters.resolve`), the fv/fl tables (:mod:`musclepipe.model.relations`), the model
catalogue and the reflex-phase option.  Nothing here imports :mod:`musclepipe.numerics.kernel` or
:mod:`musclepipe.numerics.solve`.

Physics (SPEC §1-§7, Zeren 2007 ch. 4):

* §1: Ground1 (x = 0) - left tendon - Body1 (muscle_mass/2) - [CE | PE spring | damper] - Body2
  (muscle_mass/2) - right tendon - Body3 (load_mass, pulled in +x by ``load``) or Ground2.
  Body3 is fixed (End.FIXED), free (End.FREE) or held until ``release_time`` and then free
  (End.HELD_THEN_FREE, SPEC §8).  Tendons and PE are linear springs that push and pull.
* §2: F_ce = newtons_per_gram * h(tau) * fv * fl, h(tau) = a1 exp(-tau/tau1) - a2 exp(-tau/tau2),
  tau = time since the last stimulus; F_ce pulls Body1 and Body2 together.
* §3: fv (held, from the filtered CE velocity in cm/s, linear extrapolation) and fl (L / Lo, zero
  outside [0.6, 1.4]) from the base frequency's tables, each only in the models that have it.
* §4: zero-order hold every ``filter_period`` (t_k = k dt) and an equal-weight ``filter_taps``
  moving average with zero initial history; the output includes the current sample and is held
  until the next hit.
* §6: the spindle chain between Body1 and Body2: tissue - pole (spring | damper) - SE - tissue.
  ``spindle_nodes="massless"``: the three 0.002 g nodes are dropped, the chain carries one
  tension and the pole length is a first-order state (Model 8: the SE never gets shorter than
  ``spindle_se_stop_length``; the stop then carries the compression).  ``"massive"``: the full
  model with three point masses at Body1 + 15, 23, 25 mm, at rest (pole and SE springs start
  stretched beyond their slack lengths), integrated with Radau (the check SPEC §6 asks for);
  its ``spindle_force_N`` is the first tissue spring's tension (the pull on Body1).
* §7: Ia = gv v^e + gl d + mean if d > 0 and v > 0; gl d if d > 0 and v < 0; else 0 (d in mm, v
  in mm/s, filtered); stimulus frequency F = f + Ia held over the interval.  Stimuli: t = 0 and
  the rising zero crossings of sin(2 pi phi); PRODUCT: phi = F_k t in interval k (it jumps at a
  hit where F changes; a jump from a negative to a non-negative sine is a stimulus at the hit);
  INTEGRATED: phi continuous with slope F_k.  Single twitch: the t = 0 stimulus only.

Numerics: every stimulus and the release instant are located exactly (in closed form) and the
integrator is restarted there; in models whose held inputs can change at a sample hit (fv or
reflex) it is also restarted at every hit, otherwise it runs from breakpoint to breakpoint and
the samples come from its dense output.  Default integrator DOP853 (error-controlled, so it
copes with pe_damping = 500 N s/m, eigenvalue ~ -1e5 1/s, by taking shorter steps) and Radau for
the massive spindle.
"""

from __future__ import annotations

import bisect
import math
from typing import Mapping

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

from musclepipe.model.catalogue import MODELS, End
from musclepipe.model.parameters import resolve
from musclepipe.model.protocols import ReflexPhase
from musclepipe.model.relations import FL_FACTOR, FL_RATIO, FREQUENCIES_HZ
from musclepipe.model.relations import fl as fl_table
from musclepipe.model.relations import fv as fv_table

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


class _Clock:
    """The stimulus train (SPEC §2, §7), one sample interval at a time."""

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


class _Model:
    """Right-hand side and derived quantities of one run (plain floats, no kernel code)."""

    def __init__(self, p: Mapping[str, float], f: int, load: float, fv_on: bool, fl_on: bool,
                 spindle: str | None, stop: bool, node_mass: float):
        self.p = p
        self.f = f
        self.load = float(load)
        self.fv_on, self.fl_on = fv_on, fl_on
        self.spindle = spindle  # None, "massless" or "massive"
        self.stop = stop
        self.mb = 0.5 * p["muscle_mass"]
        self.m3 = p["load_mass"]
        self.mn = node_mass
        self.fly = tuple(float(v) for v in FL_FACTOR[f])
        self.flx = tuple(float(v) for v in FL_RATIO)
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
        return np.array(y, dtype=float)

    # --- relations ------------------------------------------------------------------------
    def fl(self, ratio: float) -> float:
        x, y = self.flx, self.fly
        if ratio < x[0] or ratio > x[-1]:
            return 0.0
        i = min(max(bisect.bisect_right(x, ratio) - 1, 0), len(x) - 2)
        return y[i] + (ratio - x[i]) * (y[i + 1] - y[i]) / (x[i + 1] - x[i])

    def fv(self, v_cm_s: float) -> float:
        return float(fv_table(self.f, v_cm_s)) if self.fv_on else 1.0

    def twitch(self, tau: float) -> float:
        p = self.p
        return p["twitch_a1"] * math.exp(-tau / p["twitch_tau1"]) - p["twitch_a2"] * math.exp(-tau / p["twitch_tau2"])

    # --- massless spindle chain (SPEC §6) ---------------------------------------------------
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

        def rhs(t, y, tlast, fvh, free):
            s = y.tolist()
            x1, v1, x2, v2, x3, v3 = s[0], s[1], s[2], s[3], s[4], s[5]
            tau = t - tlast
            h = a1 * math.exp(-tau / t1) - a2 * math.exp(-tau / t2)
            L = x2 - x1
            Ld = v2 - v1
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
                return [v1, (muscle - left) / mb, v2, (right - muscle) / mb] + d3
            if spindle == "massless":
                T, lpd, _, _, _ = chain(L, Ld, s[6])
                return [v1, (muscle + T - left) / mb, v2, (right - muscle - T) / mb] + d3 + [lpd]
            ta, tp, ts, tb = tensions(s)
            return ([v1, (muscle + ta - left) / mb, v2, (right - muscle - tb) / mb] + d3
                    + [s[7], (tp - ta) / mn, s[9], (ts - tp) / mn, s[11], (tb - ts) / mn])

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
        """Ia rate (Hz) from the spindle SE length (m) and filtered SE velocity (m/s), SPEC §7."""
        p = self.p
        d = (ls - p["reflex_reference_length"]) * 1e3
        v = vs * 1e3
        if d > 0.0 and v > 0.0:
            return p["reflex_velocity_gain"] * v ** p["reflex_velocity_exponent"] + p["reflex_length_gain"] * d + p["reflex_mean_rate"]
        if d > 0.0 and v < 0.0:
            return p["reflex_length_gain"] * d
        return 0.0


#: Per-sample record layout of the solver loop (SI units).
_REC = ("x1", "x2", "x3", "vce", "vf", "fv", "fl", "ls", "vsf", "spindle_force", "ia", "F", "h")
_R = {name: i for i, name in enumerate(_REC)}


def simulate_reference(model: int, frequency: float, load: float = 0.0, duration: float | None = None,
                       overrides: Mapping[str, object] | None = None, *, twitch: bool = False,
                       end: End | None = None, reflex_phase: ReflexPhase = ReflexPhase.PRODUCT,
                       rtol: float = 1e-10, atol: float = 1e-13, spindle_nodes: str = "massless",
                       method: str | None = None, node_mass: float = SPINDLE_NODE_MASS) -> pd.DataFrame:
    """Simulate one thesis model with the reference solver; same columns/units as ``simulate``.

    Arguments as :func:`musclepipe.simulate` (SPEC §5 models 1-9, f in 20..100 Hz, load ef in N,
    duration in s, parameter overrides, single twitch, end condition, reflex phase form), plus
    the integrator's ``rtol``/``atol`` (SI state units; atol may be one value per state:
    x1 v1 x2 v2 x3 v3, then lp (massless spindle) or xa va xb vb xc vc (massive)), ``spindle_nodes`` ("massless" as the
    kernel, or "massive": the full chain with three ``node_mass`` bodies, SPEC §6, no hard
    stop) and ``method`` (scipy name; default DOP853, Radau for the massive spindle).
    One row per sample hit t_k = k * filter_period, recorded after the hit is processed (a
    stimulus exactly at t_k is already counted and has reset the twitch).
    """
    m = MODELS[int(model)]
    f = int(frequency)
    if f != frequency or f not in FREQUENCIES_HZ:
        raise ValueError(f"frequency {frequency!r} Hz has no table (SPEC §3)")
    if spindle_nodes not in ("massless", "massive"):
        raise ValueError(f"spindle_nodes {spindle_nodes!r} is not 'massless' or 'massive'")
    if spindle_nodes == "massive" and m.hard_stop:
        raise ValueError("the massive spindle has no hard stop (Model 8): use spindle_nodes='massless'")
    p = resolve(overrides)
    end = m.end if end is None else End(end)
    dur = m.duration_s if duration is None else float(duration)
    dt = p["filter_period"]
    taps = int(p["filter_taps"])
    n = int(math.floor(dur / dt + 1e-9)) + 1
    if n < 2:
        raise ValueError(f"duration {dur} s is shorter than one filter_period")
    spindle = spindle_nodes if m.spindle else None
    method = method or ("Radau" if spindle == "massive" else "DOP853")
    mod = _Model(p, f, load, m.fv, m.fl, spindle, m.hard_stop, node_mass)
    rhs = mod.make_rhs()
    clock = _Clock(reflex_phase is ReflexPhase.INTEGRATED, bool(twitch))
    trel = p["release_time"]
    held = end is End.HELD_THEN_FREE
    Lo = p["ce_optimal_length"]
    nfev = 0

    def integrate(ta, tb, y, tlast, fvh, free, dense=False):
        nonlocal nfev
        if tb <= ta:
            return y, None
        sol = solve_ivp(rhs, (ta, tb), y, method=method, rtol=rtol, atol=atol, dense_output=dense,
                        args=(tlast, fvh, bool(free)))
        if not sol.success:
            raise RuntimeError(f"reference integration failed on [{ta}, {tb}]: {sol.message}")
        nfev += sol.nfev
        return sol.y[:, -1].copy(), sol

    times = np.arange(n) * dt
    rec = np.full((n, len(_REC)), np.nan)
    counts = np.zeros(n, dtype=np.int64)
    y = mod.initial_state()

    if m.fv or m.reflex:
        # fv / the Ia rate can change at every hit: restart the integrator at every hit
        buf_v = np.zeros(taps)
        buf_s = np.zeros(taps)
        released = False
        tlast = 0.0
        nstim = 0
        for k in range(n):
            t = k * dt
            if held and not released and t >= trel - _TIE * dt:
                released = True
            free = end is End.FREE or released
            L = y[2] - y[0]
            vce = y[1] - y[3]
            buf_v[k % taps] = vce
            vf = float(np.sum(buf_v)) / taps
            fvh = mod.fv(vf * 100.0)
            ls, lsd, tsp = mod.spindle_probe(y)
            vsf = ia = 0.0
            if spindle is not None:
                buf_s[k % taps] = lsd
                vsf = float(np.sum(buf_s)) / taps
                if m.reflex:
                    ia = mod.reflex(ls, vsf)
            F = f + ia
            stim, start = clock.at_hit(k, t, F)
            if stim:
                tlast = t
                nstim += 1
            flv = mod.fl(L / Lo) if m.fl else 1.0
            rec[k] = (y[0], y[2], y[4], vce, vf, fvh, flv, ls, vsf, tsp, ia, F, mod.twitch(t - tlast))
            counts[k] = nstim
            if k == n - 1:
                break
            t_end = (k + 1) * dt
            events = [(te, "stim") for te in clock.inside(t, t_end, F, start)]
            if held and not released and t < trel < t_end - _TIE * dt:
                events.append((trel, "release"))
            events.sort(key=lambda e: e[0])
            ta = t
            for te, kind in events:
                y, _ = integrate(ta, te, y, tlast, fvh, free)
                ta = te
                if kind == "stim":
                    tlast = te
                    nstim += 1
                else:
                    released = free = True
            y, _ = integrate(ta, t_end, y, tlast, fvh, free)
    else:
        # No fv and no reflex: the held inputs never change, the stimulus train is fixed in
        # advance.  Integrate breakpoint to breakpoint, samples from the dense output.
        F = float(f)
        breaks = []  # (time, kind)
        rel_done = False
        for k in range(n):
            t = k * dt
            if held and not rel_done and t >= trel - _TIE * dt:
                breaks.append((t, "release"))
                rel_done = True
            stim, start = clock.at_hit(k, t, F)
            if stim:
                breaks.append((t, "stim"))
            if k < n - 1:
                breaks += [(te, "stim") for te in clock.inside(t, (k + 1) * dt, F, start)]
                if held and not rel_done and t < trel < (k + 1) * dt - _TIE * dt:
                    breaks.append((trel, "release"))
                    rel_done = True
        breaks.sort(key=lambda e: (e[0], e[1] != "release"))
        states = np.full((n, y.size), np.nan)
        free = end is End.FREE
        tlast = 0.0
        ta = 0.0
        stim_times = []
        for te, kind in breaks + [(times[-1], "end")]:
            y, sol = integrate(ta, te, y, tlast, 1.0, free, dense=True)
            if sol is not None:
                sel = (times >= ta - _TIE * dt) & (times <= te + _TIE * dt)
                states[sel] = sol.sol(np.clip(times[sel], ta, te)).T
            ta = te
            if kind == "stim":
                tlast = te
                stim_times.append(te)
            elif kind == "release":
                free = True
        states[0] = mod.initial_state()
        if np.isnan(states).any():
            raise RuntimeError("reference: samples left unfilled")
        st = np.array(stim_times)
        counts[:] = np.searchsorted(st, times + _TIE * dt, side="right")
        last = st[counts - 1]
        vce = states[:, 1] - states[:, 3]
        L = states[:, 2] - states[:, 0]
        rec[:, _R["x1"]] = states[:, 0]
        rec[:, _R["x2"]] = states[:, 2]
        rec[:, _R["x3"]] = states[:, 4]
        rec[:, _R["vce"]] = vce
        rec[:, _R["vf"]] = np.convolve(vce, np.ones(taps))[:n] / taps
        rec[:, _R["fv"]] = 1.0
        rec[:, _R["fl"]] = fl_table(f, L / Lo) if m.fl else 1.0
        rec[:, _R["ia"]] = 0.0
        rec[:, _R["F"]] = F
        rec[:, _R["h"]] = [mod.twitch(t - s) for t, s in zip(times, last)]
        rec[:, _R["vsf"]] = 0.0
        rec[:, _R["spindle_force"]] = 0.0
        if spindle is not None:
            probe = np.array([mod.spindle_probe(s) for s in states])
            rec[:, _R["ls"]] = probe[:, 0]
            rec[:, _R["vsf"]] = np.convolve(probe[:, 1], np.ones(taps))[:n] / taps
            rec[:, _R["spindle_force"]] = probe[:, 2]

    r = {name: rec[:, i] for i, name in enumerate(_REC)}
    kse, se0 = p["se_stiffness"], p["se_rest_length"]
    L = r["x2"] - r["x1"]
    cols = {
        "time_s": times,
        "total_length_mm": r["x3"] * 1e3,
        "ce_length_mm": L * 1e3,
        "ce_velocity_cm_s": r["vce"] * 1e2,
        "ce_velocity_filtered_cm_s": r["vf"] * 1e2,
        "se_force_N": kse * (r["x3"] - r["x2"] - se0),
        "se_left_force_N": kse * (r["x1"] - se0),
        "ce_force_N": p["newtons_per_gram"] * r["h"] * r["fv"] * r["fl"],
        "fv_factor": r["fv"],
        "fl_factor": r["fl"],
        "spindle_se_length_mm": r["ls"] * 1e3,
        "spindle_force_N": r["spindle_force"] if spindle else np.full(n, np.nan),
        "spindle_se_velocity_filtered_mm_s": r["vsf"] * 1e3 if spindle else np.full(n, np.nan),
        "ia_rate_hz": r["ia"],
        "stimulus_frequency_hz": r["F"],
        "stimulus_count": counts,
    }
    df = pd.DataFrame(cols)
    df.attrs["musclepipe"] = {
        "solver": "reference",
        "model": m.number,
        "model_name": m.name,
        "end": end.name.lower(),
        "stimulation": "single_twitch" if twitch else "tetanus",
        "reflex_phase": reflex_phase.name.lower(),
        "frequency_hz": f,
        "load_N": float(load),
        "duration_s": dur,
        "overrides": {k: float(v) for k, v in dict(overrides or {}).items()},
        "parameters": dict(p),
        "method": method,
        "rtol": rtol,
        "atol": atol,
        "spindle_nodes": spindle_nodes if spindle else None,
        "nfev": nfev,
    }
    return df
