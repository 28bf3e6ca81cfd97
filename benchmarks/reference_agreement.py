"""How closely the kernel agrees with the independent scipy solver (not a test):
`python benchmarks/reference_agreement.py`.

Runs the cases of ``tests/test_reference.py`` and prints, for each, the relative differences of
the saturation and ending points and the largest trajectory difference as a fraction of the
signal's range (the quantities that test bounds by 1e-5 and 1e-3), then the worst of each.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

import musclepipe as mp

_spec = importlib.util.spec_from_file_location("test_reference", Path(__file__).parents[1] / "tests" / "test_reference.py")
T = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(T)


def main() -> None:
    print("| case | saturation point | ending point | trajectories (of range) |\n|---|---|---|---|")
    worst = np.zeros(3)
    for case, (model, _, load, _, _, _) in T.CASES.items():
        kernel, ref = T._pair(case)
        free_unloaded = mp.MODELS[model].end is mp.End.FREE and load == 0.0
        sat_r = mp.saturation_point(ref)
        scale = float(ref.se_force_N.max() - ref.se_force_N.min()) if free_unloaded else abs(sat_r)
        sat = abs(mp.saturation_point(kernel) - sat_r) / scale
        end = abs(mp.ending_point(kernel) / mp.ending_point(ref) - 1.0)
        traj = 0.0
        for column in T.TRAJ_COLUMNS:
            b = ref[column].to_numpy()
            if np.isnan(b).all() or not np.ptp(b):
                continue
            traj = max(traj, T._range_deviation(kernel, ref, column))
        worst = np.maximum(worst, (sat, end, traj))
        print(f"| {case} | {sat:.1e} | {end:.1e} | {traj:.1e} |")
    print(f"| worst | {worst[0]:.1e} | {worst[1]:.1e} | {worst[2]:.1e} |")


if __name__ == "__main__":
    main()
