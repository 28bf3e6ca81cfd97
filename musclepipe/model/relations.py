"""Force-velocity and force-length lookup tables, one row per stimulation frequency.

Both already contain the activation scale (fv(0) = fl(1) = f/100).  Source: §4.3.2.2 (fv, from
[12]) and §4.3.2.3 (fl, eq. 4.2 for 100 Hz).  The fv lookup is Simulink's
"Interpolation-Extrapolation" (linear extrapolation past the end nodes, so fv can go negative);
the fl lookup is zero outside [0.6, 1.4] (the enabled subsystem of Fig. 4.29).
"""

from __future__ import annotations

import numpy as np

#: The frequencies the thesis allows (§4.3.2.2 i); there is no table for any other.
FREQUENCIES_HZ: tuple[int, ...] = (20, 40, 60, 80, 100)

#: fv input: CE velocity after the filter, cm/s, positive = shortening.
FV_VELOCITY_CM_S: dict[int, tuple[float, ...]] = {
    100: (-44, -33, -22, -11, -5.5, 0, 5.5, 11, 16.5, 22, 27.5, 33, 38.5, 44),
    80: (-44, -33, -22, -11, -5, 0, 5.5, 11, 16.5, 22, 27.5, 33, 38.5),  # -5, not -5.5, in the thesis
    60: (-44, -33, -22, -11, -5.5, 0, 5.5, 11, 16.5, 22, 27.5, 33),
    40: (-44, -33, -22, -11, -5.5, 0, 5.5, 11, 16.5, 22, 27.5),
    20: (-44, -33, -22, -11, -5.5, 0, 5.5, 11, 16.5, 22),
}
FV_FACTOR: dict[int, tuple[float, ...]] = {
    100: (1.3, 1.3, 1.3, 1.29, 1.25, 1, 0.5, 0.3, 0.2, 0.15, 0.10, 0.06, 0.0357, 0),
    80: (1.05, 1.05, 1.05, 1.025, 0.97, 0.8, 0.3667, 0.2335, 0.1556, 0.116675, 0.07334, 0.02778, 0),
    60: (0.80, 0.80, 0.80, 0.78, 0.75, 0.6, 0.31, 0.17, 0.09, 0.0555, 0.032, 0),
    40: (0.53, 0.53, 0.53, 0.525, 0.5, 0.4, 0.17, 0.0905, 0.055, 0.0225, 0),
    20: (0.26, 0.26, 0.26, 0.25, 0.23, 0.2, 0.08, 0.043, 0.019, 0),
}

#: fl input: CE length / Lo.
FL_RATIO: tuple[float, ...] = (0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4)
FL_FACTOR: dict[int, tuple[float, ...]] = {
    100: (0, 0.4375, 0.75, 0.9375, 1, 0.9375, 0.75, 0.4375, 0),
    80: (0, 0.35, 0.6, 0.72, 0.8, 0.72, 0.6, 0.35, 0),
    60: (0, 0.2625, 0.45, 0.5625, 0.6, 0.5625, 0.45, 0.2625, 0),
    40: (0, 0.175, 0.3, 0.36, 0.4, 0.36, 0.3, 0.175, 0),
    20: (0, 0.0875, 0.15, 0.177, 0.2, 0.177, 0.15, 0.0875, 0),
}

#: Vmax = 11 Lo/s = 44 cm/s (§4.3.2.2 ii).
VMAX_CM_S = 44.0

FV_MAX_NODES = max(len(v) for v in FV_VELOCITY_CM_S.values())


def fv(frequency: int, velocity_cm_s):
    """Force-velocity factor with linear extrapolation (numpy reference of the kernel lookup)."""
    x = np.asarray(FV_VELOCITY_CM_S[frequency], float)
    y = np.asarray(FV_FACTOR[frequency], float)
    v = np.asarray(velocity_cm_s, float)
    out = np.interp(v, x, y)
    lo, hi = v < x[0], v > x[-1]
    out = np.where(lo, y[0] + (v - x[0]) * (y[1] - y[0]) / (x[1] - x[0]), out)
    out = np.where(hi, y[-1] + (v - x[-1]) * (y[-1] - y[-2]) / (x[-1] - x[-2]), out)
    return out


def fl(frequency: int, ratio):
    """Force-length factor, exactly 0 outside [0.6, 1.4]."""
    r = np.asarray(ratio, float)
    out = np.interp(r, FL_RATIO, FL_FACTOR[frequency])
    return np.where((r < FL_RATIO[0]) | (r > FL_RATIO[-1]), 0.0, out)


def fv_arrays(frequency: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Padded (nodes, values, count) arrays for the compiled kernel."""
    n = len(FV_VELOCITY_CM_S[frequency])
    x = np.zeros(FV_MAX_NODES)
    y = np.zeros(FV_MAX_NODES)
    x[:n] = FV_VELOCITY_CM_S[frequency]
    y[:n] = FV_FACTOR[frequency]
    return x, y, n
