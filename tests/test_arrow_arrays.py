"""The summaries-only path never loads pandas: ``arrow_arrays.array`` against ``pa.array``, and a
sweep and ``analyze`` from the command line with pandas refused (pyarrow imports it on its first
``pa.array``, ``pa.scalar`` or ``pyarrow.dataset``; 0.13-0.17 s of each process's start)."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from musclepipe.numerics.arrow_arrays import array

CASES = [
    ([1, None, -3], pa.int8()), ([], pa.int32()), ([2**40, None], pa.int64()), ([7, 300], pa.int16()),
    ([2**63 + 5, 0], pa.uint64()), ([1.5, math.nan, None, -0.0], pa.float64()), ([None], pa.float64()),
    ([0.25, None], pa.float32()), (["a", None, "żółw", "", "x" * 300], pa.string()), ([None, None], pa.string()),
    ([True, None, False] * 7, pa.bool_()), ([False] * 9, pa.bool_()),
    (np.arange(5), pa.int16()), (np.array([1.0, np.nan, -0.0]), pa.float64()), (np.array([True, False]), pa.bool_()),
]


def _same(a: pa.Array, b: pa.Array) -> bool:
    """Equal values, nulls and float bits (``Array.equals`` calls NaN unequal to itself)."""
    if a.type != b.type or len(a) != len(b) or a.null_count != b.null_count:
        return False
    if pa.types.is_floating(a.type):
        x, y = a.to_pylist(), b.to_pylist()
        return all((u is None and v is None) or (u is not None and v is not None
                                                  and np.array(u).tobytes() == np.array(v).tobytes())
                   for u, v in zip(x, y))
    return a.equals(b)


@pytest.mark.parametrize("values,type_", CASES, ids=[f"{t}-{i}" for i, (_, t) in enumerate(CASES)])
def test_array_is_pa_array(values, type_):
    a = array(values, type_)
    a.validate(full=True)
    assert _same(a, pa.array(values, type_))


def test_array_hands_other_types_to_pyarrow():
    assert array([1, 2], pa.int64()).type == pa.int64()
    assert array([b"x"], pa.binary()).equals(pa.array([b"x"], pa.binary()))


#: a finder that refuses pandas and says who asked (pyarrow's probe swallows the ImportError,
#: so a refused import shows only in this line); the CLI then runs in this process, and its
#: forked workers inherit the finder
_REFUSE_PANDAS = textwrap.dedent("""
    import sys, traceback
    class Refuse:
        def find_spec(self, name, path, target=None):
            if name == "pandas" or name.startswith("pandas."):
                where = [f"{f.filename}:{f.lineno}" for f in traceback.extract_stack() if "/musclepipe/" in f.filename]
                print("PANDAS REQUESTED from " + " <- ".join(where[-3:][::-1]), file=sys.stderr, flush=True)
                raise ImportError("pandas refused")
    sys.meta_path.insert(0, Refuse())
    sys.argv = ["musclepipe", *sys.argv[1:]]
    from musclepipe.cli.main import main
    main()
""")

CONFIG = """
[sweep]
name = "nopandas"
models = 4
frequencies = [20, 60]
loads = [0.0, 2.0, 4.0]
duration = 0.5
[sweep.set]
se_stiffness = [1500, 3000]
[sweep.output]
traces = false
"""


def _cli(*args):
    r = subprocess.run([sys.executable, "-c", _REFUSE_PANDAS, *map(str, args)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "PANDAS REQUESTED" not in r.stderr, r.stderr[-2000:]
    return r


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_summaries_sweep_and_analyze_never_load_pandas(tmp_path, jobs):
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIG)
    data = tmp_path / "d"
    _cli("sweep", cfg, "--data", data, "--jobs", jobs)
    _cli("sweep", cfg, "--data", data, "--jobs", jobs)  # the resume: every run read back as complete
    assert "12 runs" in _cli("analyze", "--data", data).stdout
    points = pq.read_table(data / "processed" / "points.parquet")
    assert points.num_rows == 12
    changed = points.column("changed_parameters").to_pylist()
    assert sorted(set(changed)) == ['{"se_stiffness": 3000.0}', "{}"]
    assert points.column("thesis_parameters").to_pylist() == [c == "{}" for c in changed]
