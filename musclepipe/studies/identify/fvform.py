"""The unknown force-velocity relation, as the simulator takes it: a table of fv at velocity nodes
(§4.3.2.2: linear interpolation, linear extrapolation), given as fv/fv(0) at the nodes.

``nodes`` (default): one unknown per node but v = 0 (fv/fv(0) = 1 there by definition), which is
the simulator's own representation.  ``hill``: fv/fv(0) = (1 - v/vmax) / (1 + v/(k vmax)) for
shortening (Hill 1938; v > 0) and fecc - (fecc - 1) / (1 - v/ve) for lengthening, sampled at the
nodes; four unknowns.  fv(0) itself is not identifiable apart from the gain and the fl scale
(issue 13: gain x fl scale is an exact degeneracy); one force scale carries it.
"""

from __future__ import annotations

import numpy as np

from musclepipe.model.relations import interp_extrap

RATIO_BOUNDS = (-0.5, 3.0)
HILL = (("vmax_cm_s", 44.0, 5.0, 300.0), ("hill_k", 0.25, 0.02, 3.0),
        ("ecc_plateau", 1.3, 1.0, 2.5), ("ecc_velocity_cm_s", 3.0, 0.2, 60.0))


class NodeForm:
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


class HillForm:
    """Hill's hyperbola for shortening, a saturating eccentric branch, sampled at the nodes."""

    names = tuple(h[0] for h in HILL)

    def __init__(self, nodes, start_table=None):
        self.nodes = np.asarray(nodes, float)
        self.x0 = np.array([h[1] for h in HILL])
        self.lower = np.array([h[2] for h in HILL])
        self.upper = np.array([h[3] for h in HILL])

    def ratios(self, u: np.ndarray) -> np.ndarray:
        vmax, k, fecc, ve = u
        v = self.nodes
        vs = np.maximum(v, 0.0)  # each branch on its own side of 0 (no 1 + v/(k vmax) = 0 below it)
        short = (1 - vs / vmax) / (1 + vs / (k * vmax))
        length = fecc - (fecc - 1) / (1 - np.minimum(v, 0.0) / ve)
        return np.where(v >= 0, short, length)

    def support(self, vmin: float, vmax: float) -> np.ndarray:
        return np.ones(len(HILL), bool)

    def gradient(self, u: np.ndarray) -> np.ndarray:
        g = np.zeros((self.nodes.size, len(HILL)))
        for j in range(len(HILL)):
            h = 1e-6 * max(1.0, abs(u[j]))
            e = np.zeros(len(HILL))
            e[j] = h
            g[:, j] = (self.ratios(u + e) - self.ratios(u - e)) / (2 * h)
        return g


def make_form(form: str, nodes, start_table):
    return (HillForm if form == "hill" else NodeForm)(nodes, start_table)
