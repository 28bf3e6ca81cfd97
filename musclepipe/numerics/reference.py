"""An independent reference solver: plain Python right-hand side + scipy's adaptive integrators.

Purpose: check :func:`musclepipe.simulate` (the compiled fixed-step kernel) against a second
computation that shares none of its code.  Only the data are shared: parameter values
(:func:`musclepipe.model.parameters.resolve`), the fv/fl tables (:mod:`musclepipe.model.relations`), the model
catalogue and the reflex-phase option.  Nothing here imports :mod:`musclepipe.numerics.kernel` or
:mod:`musclepipe.numerics.solve`.

Physics (docs/spec.md §1-§7, Zeren 2007 ch. 4):

* §1: Ground1 (x = 0) - left tendon - Body1 (muscle_mass/2) - [CE | PE spring | damper] - Body2
  (muscle_mass/2) - right tendon - Body3 (load_mass, pulled in +x by ``load``) or Ground2.
  Body3 is fixed (End.FIXED), free (End.FREE) or held until ``release_time`` and then free
  (End.HELD_THEN_FREE, docs/spec.md §8).  Tendons and PE are linear springs that push and pull.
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
  stretched beyond their slack lengths), integrated with Radau (the check docs/spec.md §6 asks for);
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

import math
from typing import Mapping

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp

from musclepipe.model.catalogue import MODELS, End
from musclepipe.model.parameters import resolve
from musclepipe.model.protocols import ReflexPhase, as_excitation
from musclepipe.model.relations import Relations, as_relations
from musclepipe.numerics.reference_model import _TIE, SPINDLE_NODE_MASS, Clock, RunModel

#: Per-sample record layout of the solver loop (SI units).
_REC = ("x1", "x2", "x3", "vce", "vf", "fv", "fl", "ls", "vsf", "spindle_force", "ia", "F", "h")
_R = {name: i for i, name in enumerate(_REC)}


def simulate_reference(model: int, frequency: float, load: float = 0.0, duration: float | None = None,
                       overrides: Mapping[str, object] | None = None, *, twitch: bool = False,
                       end: End | None = None, reflex_phase: ReflexPhase = ReflexPhase.PRODUCT,
                       rtol: float = 1e-10, atol: float = 1e-13, spindle_nodes: str = "massless",
                       method: str | None = None, node_mass: float = SPINDLE_NODE_MASS,
                       relations: Relations | str | None = None, excitation: object = None) -> pd.DataFrame:
    """Simulate one thesis model with the reference solver; same columns/units as ``simulate``.

    Arguments as :func:`musclepipe.simulate` (docs/spec.md §5 models 1-9, f in 20..100 Hz, load ef in N,
    duration in s, parameter overrides, single twitch, end condition, reflex phase form), plus
    the integrator's ``rtol``/``atol`` (SI state units; atol may be one value per state:
    x1 v1 x2 v2 x3 v3, then lp (massless spindle) or xa va xb vb xc vc (massive)), ``spindle_nodes`` ("massless" as the
    kernel, or "massive": the full chain with three ``node_mass`` bodies, docs/spec.md §6, no hard
    stop), ``method`` (scipy name; default DOP853, Radau for the massive spindle) and
    ``relations`` and ``excitation`` (as :func:`musclepipe.simulate`: the fv/fl tables, default
    the thesis's; the excitation sampled at each hit and held, an activation state last in y).
    One row per sample hit t_k = k * filter_period, recorded after the hit is processed (a
    stimulus exactly at t_k is already counted and has reset the twitch).
    """
    m = model if hasattr(model, "spindle") else MODELS[int(model)]
    rel = as_relations(relations)
    f = int(frequency)
    if f != frequency or f not in rel.frequencies:
        raise ValueError(f"frequency {frequency!r} Hz has no table (docs/spec.md §3)")
    if spindle_nodes not in ("massless", "massive"):
        raise ValueError(f"spindle_nodes {spindle_nodes!r} is not 'massless' or 'massive'")
    if spindle_nodes == "massive" and m.hard_stop:
        raise ValueError("the massive spindle has no hard stop (Model 8): use spindle_nodes='massless'")
    exc = as_excitation(excitation)
    p = resolve(overrides, exc is not None)
    end = m.end if end is None else End(end)
    dur = m.duration_s if duration is None else float(duration)
    dt = p["filter_period"]
    taps = int(p["filter_taps"])
    n = int(math.floor(dur / dt + 1e-9)) + 1
    if n < 2:
        raise ValueError(f"duration {dur} s is shorter than one filter_period")
    spindle = spindle_nodes if m.spindle else None
    method = method or ("Radau" if spindle == "massive" else "DOP853")
    mod = RunModel(p, f, load, m.fv, m.fl, spindle, m.hard_stop, node_mass, rel, activation=exc is not None)
    rhs = mod.make_rhs()
    clock = Clock(reflex_phase is ReflexPhase.INTEGRATED, bool(twitch))
    trel = p["release_time"]
    held = end is End.HELD_THEN_FREE
    Lo = p["ce_optimal_length"]
    nfev = 0

    def integrate(ta, tb, y, tlast, fvh, free, dense=False, u=0.0):
        nonlocal nfev
        if tb <= ta:
            return y, None
        sol = solve_ivp(rhs, (ta, tb), y, method=method, rtol=rtol, atol=atol, dense_output=dense,
                        args=(tlast, fvh, bool(free), u))
        if not sol.success:
            raise RuntimeError(f"reference integration failed on [{ta}, {tb}]: {sol.message}")
        nfev += sol.nfev
        return sol.y[:, -1].copy(), sol

    times = np.arange(n) * dt
    rec = np.full((n, len(_REC)), np.nan)
    counts = np.zeros(n, dtype=np.int64)
    y = mod.initial_state()

    act = np.full(n, np.nan)
    if m.fv or m.reflex or exc is not None:
        # fv / the Ia rate / the excitation can change at every hit: restart the integrator there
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
            u = exc.at(t) if exc is not None else 0.0
            if exc is not None:
                act[k] = y[-1]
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
                y, _ = integrate(ta, te, y, tlast, fvh, free, u=u)
                ta = te
                if kind == "stim":
                    tlast = te
                    nstim += 1
                else:
                    released = free = True
            y, _ = integrate(ta, t_end, y, tlast, fvh, free, u=u)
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
        rec[:, _R["fl"]] = rel.fl_factor(f, L / Lo) if m.fl else 1.0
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
        "ce_force_N": (p["ce_max_force"] * act if exc is not None else p["newtons_per_gram"] * r["h"]) * r["fv"] * r["fl"],
        "fv_factor": r["fv"],
        "fl_factor": r["fl"],
        "spindle_se_length_mm": r["ls"] * 1e3,
        "spindle_force_N": r["spindle_force"] if spindle else np.full(n, np.nan),
        "spindle_se_velocity_filtered_mm_s": r["vsf"] * 1e3 if spindle else np.full(n, np.nan),
        "ia_rate_hz": r["ia"],
        "stimulus_frequency_hz": r["F"],
        "stimulus_count": counts,
    }
    if exc is not None:
        cols["activation"] = act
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
        "overrides": {k: p[k] for k in dict(overrides or {})},  # resolved ("30mm" -> 0.03)
        "parameters": dict(p),
        "method": method,
        "rtol": rtol,
        "atol": atol,
        "spindle_nodes": spindle_nodes if spindle else None,
        "nfev": nfev,
        "relations": rel.metadata(),
    }
    return df
