"""The unknown force-velocity relation, as the simulator takes it: a table of fv at velocity nodes
(§4.3.2.2: linear interpolation, linear extrapolation), given as fv/fv(0) at the nodes.

``table`` (default; ``nodes`` in a prior file): one unknown per node but v = 0 (fv/fv(0) = 1
there by definition), which is the simulator's own representation.  ``hill``: a continuous curve
with four unknowns, fv/fv(0) = (1 - v/vmax) / (1 + v/(k vmax)) for shortening (Hill 1938;
v > 0; k = a/F0, b = k vmax) and fecc - (fecc - 1) / (1 - v/ve) for lengthening (a saturating
eccentric branch, FitzHugh 1977 / Katz 1939: 1 at v = 0, the plateau fecc far out), given to the
simulator as a dense table (:func:`dense_grid`: 0.05 cm/s near 0, where it bends most, to 1 cm/s
beyond 22 cm/s).  ``spline``: a monotone decreasing cubic (PCHIP, Fritsch-Carlson) through knots, one on
each side of v = 0 (the curve may bend there), parametrised by the non-negative steps between
knots (so decreasing by construction), also given as a dense table; its knots are chosen by
cross-validation (:mod:`.splinecv`) unless given.  fv(0) itself is not
identifiable apart from the gain and the fl scale (gain x fl scale is an exact degeneracy); one
force scale carries it.  Every form evaluates fv/fv(0) at any velocities (:meth:`at`) for
fv.csv.
"""

from __future__ import annotations

import numpy as np

from musclepipe.model.relations import interp_extrap

RATIO_BOUNDS = (-0.5, 3.0)
HILL = (("vmax_cm_s", 44.0, 5.0, 300.0), ("hill_k", 0.25, 0.02, 3.0),
        ("ecc_plateau", 1.3, 1.0, 2.5), ("ecc_velocity_cm_s", 3.0, 0.2, 60.0))
FORMS = ("table", "hill", "spline")
STEP_BOUNDS = (0.0, 2.0)  # a spline's step between two knots, in fv/fv(0)
#: (|v| up to, spacing) of the dense table a continuous form is given to the simulator as (cm/s):
#: linear interpolation errs by h^2 f''/8: <= 1e-5 fv(0) within 22 cm/s for a Hill curve with
#: k vmax >= 13 cm/s (f'' = 2 (1 + k) k vmax / (v + k vmax)^3)
DENSE_SPACING = ((5.5, 0.05), (11.0, 0.1), (22.0, 0.25), (66.0, 1.0))


def dense_grid(scale: float = 1.0) -> np.ndarray:
    """Velocities (cm/s) -66 ... 66, spaced as :data:`DENSE_SPACING` times ``scale``."""
    pos, at = [0.0], 0.0
    for edge, h in DENSE_SPACING:
        n = int(round((edge - at) / (h * scale)))
        pos += list(np.linspace(at, edge, n + 1)[1:])
        at = edge
    pos = np.round(np.array(pos), 9)
    return np.concatenate([-pos[:0:-1], pos])


class _Form:
    """What every form has: fv/fv(0) at any velocities and its gradient there (by central
    differences where the form has no closed one)."""

    def at(self, u: np.ndarray, v) -> np.ndarray:
        return interp_extrap(self.nodes, self.ratios(u), v)

    def gradient_at(self, u: np.ndarray, v) -> np.ndarray:
        """d fv/fv(0) at v / d u (velocities x unknowns)."""
        v = np.asarray(v, float)
        g = np.zeros((v.size, len(u)))
        for j in range(len(u)):
            h = 1e-6 * max(1.0, abs(u[j]))
            e = np.zeros(len(u))
            e[j] = h
            g[:, j] = (self.at(u + e, v) - self.at(u - e, v)) / (2 * h)
        return g

    def support(self, vmin: float, vmax: float) -> np.ndarray:
        return np.ones(len(self.x0), bool)

    def gradient(self, u: np.ndarray) -> np.ndarray:
        """d ratios / d u at the simulator's nodes."""
        return self.gradient_at(u, self.nodes)

    def derived(self, u: np.ndarray) -> dict[str, float]:
        """The form's own parameters for parameters.csv (functions of u)."""
        return {}


class NodeForm(_Form):
    """fv/fv(0) at every node but 0."""

    def __init__(self, nodes, start_table):
        self.nodes = np.asarray(nodes, float)
        self.zero = int(np.flatnonzero(self.nodes == 0.0)[0])
        self.free = np.flatnonzero(self.nodes != 0.0)
        x, y = start_table
        start = interp_extrap(x, y, self.nodes) / float(interp_extrap(x, y, 0.0))
        self.x0 = np.clip(start[self.free], *RATIO_BOUNDS)
        self.lower = np.full(self.free.size, RATIO_BOUNDS[0])
        self.upper = np.full(self.free.size, RATIO_BOUNDS[1])
        self.names = tuple(f"fv@{v:g}" for v in self.nodes[self.free])

    def ratios(self, u: np.ndarray) -> np.ndarray:
        r = np.ones(self.nodes.size)
        r[self.free] = u
        return r

    def support(self, vmin: float, vmax: float) -> np.ndarray:
        """Which unknowns the filtered velocities in [vmin, vmax] depend on (node j acts on
        (x[j-1], x[j+1]); the two end nodes also on the extrapolation beyond)."""
        x = self.nodes
        n = x.size
        lo = np.array([-np.inf if j <= 1 else x[j - 1] for j in range(n)])
        hi = np.array([np.inf if j >= n - 2 else x[j + 1] for j in range(n)])
        return ((vmax > lo) & (vmin < hi))[self.free]

    def gradient(self, u: np.ndarray) -> np.ndarray:
        """d ratios / d u (nodes x unknowns)."""
        g = np.zeros((self.nodes.size, self.free.size))
        g[self.free, np.arange(self.free.size)] = 1.0
        return g

    def gradient_at(self, u: np.ndarray, v) -> np.ndarray:
        """Linear interpolation's weights (the table is linear in u)."""
        eye = np.eye(self.nodes.size)
        g = np.column_stack([interp_extrap(self.nodes, eye[i], v) for i in range(self.nodes.size)])
        return np.atleast_2d(g)[:, self.free]


def hill(v, vmax: float, k: float, fecc: float, ve: float) -> np.ndarray:
    """fv/fv(0) of the hill form (module doc) at velocities v (cm/s)."""
    v = np.asarray(v, float)
    vs = np.maximum(v, 0.0)  # each branch on its own side of 0 (no 1 + v/(k vmax) = 0 below it)
    short = (1 - vs / vmax) / (1 + vs / (k * vmax))
    length = fecc - (fecc - 1) / (1 - np.minimum(v, 0.0) / ve)
    return np.where(v >= 0, short, length)


class HillForm(_Form):
    """Hill's hyperbola for shortening, a saturating eccentric branch, as a dense table."""

    names = tuple(h[0] for h in HILL)

    def __init__(self, nodes=None, start_table=None):
        self.nodes = dense_grid()
        self.x0 = np.array([h[1] for h in HILL])
        self.lower = np.array([h[2] for h in HILL])
        self.upper = np.array([h[3] for h in HILL])

    def ratios(self, u: np.ndarray) -> np.ndarray:
        return hill(self.nodes, *u)

    def at(self, u: np.ndarray, v) -> np.ndarray:
        return hill(v, *u)

    def derived(self, u: np.ndarray) -> dict[str, float]:
        vmax, k, fecc, ve = (float(a) for a in u)
        return {"hill_a_over_F0": k, "hill_b_cm_s": k * vmax}


def spline_knots(nodes) -> np.ndarray:
    """The nodes and, within 22 cm/s, their midpoints (a fixed knot set; :mod:`.splinecv` chooses
    one by cross-validation instead when none is given)."""
    x = np.asarray(nodes, float)
    mid = 0.5 * (x[1:] + x[:-1])
    return np.sort(np.concatenate([x, mid[np.abs(mid) <= 22.0]]))


class SplineForm(_Form):
    """A monotone decreasing PCHIP through knots (module doc; ``knots`` default
    :func:`spline_knots` of the nodes, 0 always among them); the unknowns are the steps between
    consecutive knots, outward from v = 0 on each side (all >= 0)."""

    def __init__(self, nodes, start_table, knots=None):
        k = spline_knots(nodes) if knots is None else np.unique(np.concatenate([np.asarray(knots, float), [0.0]]))
        self.knots = k
        self.zero = int(np.flatnonzero(self.knots == 0.0)[0])
        self.nodes = dense_grid()
        x, y = start_table
        self.x0 = self.steps(interp_extrap(x, y, self.knots) / float(interp_extrap(x, y, 0.0)))
        self.lower = np.full(self.x0.size, STEP_BOUNDS[0])
        self.upper = np.full(self.x0.size, STEP_BOUNDS[1])
        self.names = tuple(f"step@{v:g}" for v in np.concatenate([self.knots[:self.zero][::-1],
                                                                   self.knots[self.zero + 1:]]))

    def steps(self, r: np.ndarray) -> np.ndarray:
        """The unknowns whose knot values are ``r`` (fv/fv(0) at the knots; one that is not
        monotone is made so)."""
        r = np.minimum.accumulate(np.asarray(r, float) / r[self.zero])
        z = self.zero
        steps = np.concatenate([(r[:z] - r[1:z + 1])[::-1], r[z:-1] - r[z + 1:]])
        return np.clip(steps, *STEP_BOUNDS)

    def support(self, vmin: float, vmax: float) -> np.ndarray:
        """Which steps the filtered velocities in [vmin, vmax] depend on.  PCHIP's curve between
        knots m and m + 1 reads the values at knots m - 1 ... m + 2 of its own side of 0; a step
        outward of knot q moves every value beyond q: so the step ending at knot z + 1 + i
        (shortening side) reaches the data when they pass knot max(z, z + i - 1), the one ending
        at z - 1 - i (lengthening) when they pass knot min(z, z - i + 1)."""
        k, z = self.knots, self.zero
        neg = [vmin < k[min(z - i + 1, z)] for i in range(z)]
        pos = [vmax > k[max(z + i - 1, z)] for i in range(k.size - 1 - z)]
        return np.array(neg + pos, bool)

    def knot_values(self, u: np.ndarray) -> np.ndarray:
        z = self.zero
        neg = 1 + np.cumsum(u[:z])  # outward from 0 to the lowest knot
        pos = 1 - np.cumsum(u[z:])
        return np.concatenate([neg[::-1], [1.0], pos])

    def at(self, u: np.ndarray, v) -> np.ndarray:
        """fv/fv(0) at v: a PCHIP on each side of 0, so the curve may bend at 0 (a muscle's slope
        there differs between lengthening and shortening: Katz 1939), linear beyond the end knots."""
        from scipy.interpolate import PchipInterpolator

        k, y, z = self.knots, self.knot_values(u), self.zero
        v = np.asarray(v, float)
        out = np.empty(v.shape)
        for side, kk, yy in ((v < 0, k[:z + 1], y[:z + 1]), (v >= 0, k[z:], y[z:])):
            f = PchipInterpolator(kk, yy, extrapolate=False)
            d = f.derivative()
            w = v[side]
            out[side] = np.where(w < kk[0], yy[0] + (w - kk[0]) * d(kk[0]),
                                 np.where(w > kk[-1], yy[-1] + (w - kk[-1]) * d(kk[-1]), f(np.clip(w, kk[0], kk[-1]))))
        return out

    def ratios(self, u: np.ndarray) -> np.ndarray:
        return self.at(u, self.nodes)


def make_form(form: str, nodes, start_table, knots=None):
    """The form's object; ``knots``: the spline's (None: :func:`spline_knots`)."""
    if form == "spline":
        return SplineForm(nodes, start_table, knots)
    return {"hill": HillForm}.get(form, NodeForm)(nodes, start_table)
