"""The thesis's reported tables (immutable reference data shipped in the package,
``musclepipe/model/data/thesis_tables.csv``).

Each cell carries its tolerance: ``tolerance_pct`` of the value, or half a unit of the last
printed digit where that is larger.  Cells with a ``note`` starting "inconsistent" are not
fitted: they are checked to contradict the isometric identity instead.
"""

from __future__ import annotations

from importlib import resources

import pandas as pd

#: Package data: found the same way in an editable install, a wheel or a zip.
_CSV = resources.files("musclepipe.model") / "data" / "thesis_tables.csv"


def reference_tables() -> pd.DataFrame:
    df = pd.read_csv(_CSV, keep_default_na=False)
    half_unit = 0.5 * 10.0 ** (-df["printed_decimals"].astype(float))
    df["tolerance_abs"] = (df["tolerance_pct"] / 100.0 * df["value"].abs()).where(
        lambda x: x >= half_unit, half_unit)
    df["inconsistent"] = df["note"].str.startswith("inconsistent")
    return df


#: Cells we reproduce just outside their tolerance, with what we measured about them.  The
#: comparison gives them the verdict ``known_deviation`` (not ``pass``) while the deviation stays
#: on the side of ``sign`` within ``limit_pct``, and ``fail`` (compare exits 1, CI goes red) as soon as it drifts further.
KNOWN_DEVIATIONS = {
    (5.5, 60): dict(
        limit_pct=0.31,
        sign=-1,  # ours is below the thesis's value; a deviation of the other sign is a fail
        reason=("Model 9 at 60 Hz: 3.6788 N vs 3.69 N is -0.305 % (tolerance 0.300 %); it is the "
                "refined-step limit (1e-7 relative) and the independent scipy solver agrees, so "
                "the gap is not our numerics; the ripple's time mean over the same window is 3.7026 N "
                "(+0.34 %), and the thesis's 3.69 N lies between the two, so its reading of the "
                "ripple off the scope (or ode45 at its default rtol 1e-3) is the likely source"),
    ),
}
