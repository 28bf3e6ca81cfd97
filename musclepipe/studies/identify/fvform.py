"""The unknown force-velocity relation, as the simulator takes it: a table of fv at velocity nodes
(§4.3.2.2: linear interpolation, linear extrapolation), given as fv/fv(0) at the nodes.

``table`` (default; ``nodes`` in a prior file): one unknown per node but v = 0 (fv/fv(0) = 1
there by definition), which is the simulator's own representation.  ``hill``: a continuous curve
with four unknowns, fv/fv(0) = (1 - v/vmax) / (1 + v/(k vmax)) for shortening (Hill 1938;
v > 0; k = a/F0, b = k vmax) and fecc - (fecc - 1) / (1 - v/ve) for lengthening (a saturating
eccentric branch, FitzHugh 1977 / Katz 1939: 1 at v = 0, the plateau fecc far out), given to the
simulator as a dense table (:func:`dense_grid`: 0.05 cm/s near 0, where it bends most, to 1 cm/s
beyond 22 cm/s).  ``spline``: a monotone decreasing cubic (PCHIP, Fritsch-Carlson) through knots
at the thesis's nodes and their midpoints within 22 cm/s, parametrised by the non-negative steps
between knots (so decreasing by construction), also given as a dense table.  fv(0) itself is not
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
    """The nodes and, within 22 cm/s, their midpoints."""
    x = np.asarray(nodes, float)
    mid = 0.5 * (x[1:] + x[:-1])
    return np.sort(np.concatenate([x, mid[np.abs(mid) <= 22.0]]))


class SplineForm(_Form):
    """A monotone decreasing PCHIP through knots (module doc); the unknowns are the steps
    between consecutive knots, outward from v = 0 on each side (all >= 0)."""

    def __init__(self, nodes, start_table):
        self.knots = spline_knots(nodes)
        self.zero = int(np.flatnonzero(self.knots == 0.0)[0])
        self.nodes = dense_grid()
        x, y = start_table
        r = interp_extrap(x, y, self.knots) / float(interp_extrap(x, y, 0.0))
        r = np.minimum.accumulate(r)  # a start table that is not monotone: made so
        steps = np.concatenate([(r[:self.zero] - r[1:self.zero + 1])[::-1], r[self.zero:-1] - r[self.zero + 1:]])
        self.x0 = np.clip(steps, *STEP_BOUNDS)
        self.lower = np.full(self.x0.size, STEP_BOUNDS[0])
        self.upper = np.full(self.x0.size, STEP_BOUNDS[1])
        self.names = tuple(f"step@{v:g}" for v in np.concatenate([self.knots[:self.zero][::-1],
                                                                   self.knots[self.zero + 1:]]))

    def knot_values(self, u: np.ndarray) -> np.ndarray:
        z = self.zero
        neg = 1 + np.cumsum(u[:z])  # outward from 0 to the lowest knot
        pos = 1 - np.cumsum(u[z:])
        return np.concatenate([neg[::-1], [1.0], pos])

    def at(self, u: np.ndarray, v) -> np.ndarray:
        from scipy.interpolate import PchipInterpolator

        k, y = self.knots, self.knot_values(u)
        f = PchipInterpolator(k, y, extrapolate=False)
        v = np.asarray(v, float)
        d = f.derivative()
        out = f(np.clip(v, k[0], k[-1]))
        return np.where(v < k[0], y[0] + (v - k[0]) * d(k[0]), np.where(v > k[-1], y[-1] + (v - k[-1]) * d(k[-1]), out))

    def ratios(self, u: np.ndarray) -> np.ndarray:
        return self.at(u, self.nodes)


def make_form(form: str, nodes, start_table):
    return {"hill": HillForm, "spline": SplineForm}.get(form, NodeForm)(nodes, start_table)
