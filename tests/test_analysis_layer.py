"""The analysis layer reads runs, it never makes them: no module under musclepipe/analysis imports
the solver (numerics.solve, reference, the kernel, ...) or the sweep runner, or calls
``simulate`` / ``simulate_batch`` / ``simulate_reference`` / ``run_sweep`` by any name (AST, as
tests/test_layers.py).  And :class:`musclepipe.analysis.runs.RunSource`, through which they read:
the bits of ``simulate``, one-line errors that name the config to sweep."""

from __future__ import annotations

import ast

import pytest
from conftest import cli_in_process
from test_layers import PACKAGE, imported_modules, module_name, root_exports

from musclepipe.analysis.runs import QUICK_RELEASE_CONFIG, THESIS_CONFIG, RunSource
from musclepipe.errors import InputError
from musclepipe.model.protocols import ReflexPhase
from musclepipe.numerics.solve import simulate

#: What the analysis may take from numerics: quantities computed from a run's frame, and Arrow
#: arrays made without pandas (no simulator in either).
ALLOWED_NUMERICS = ("musclepipe.numerics.quantities", "musclepipe.numerics.summary", "musclepipe.numerics.arrow_arrays")
#: Modules that run the simulator (the sweep runner included).
FORBIDDEN_MODULES = ("musclepipe.numerics", "musclepipe.pipeline.execute", "musclepipe.pipeline.chunks",
                     "musclepipe.pipeline.executors")
FORBIDDEN_NAMES = {"simulate", "simulate_batch", "simulate_reference", "run_sweep"}


def solver_uses(source: str, module: str, is_package: bool = False) -> list[str]:
    """Imports of a module that runs the simulator, and names of the functions that do, in ``source``."""
    tree = ast.parse(source)
    names = {m for _, m in imported_modules(source, module, is_package, root_exports())}
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):  # `from musclepipe.numerics import solve`: the submodule counts
            base = node.module
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            names |= {f"{base}.{a.name}" for a in node.names}
    out = [f"imports {m}" for m in sorted(names)
           if any(m == f or m.startswith(f + ".") for f in FORBIDDEN_MODULES)
           and not any(m == a or m.startswith(a + ".") for a in ALLOWED_NUMERICS)
           and m != "musclepipe.numerics"  # the package alone runs nothing; what is taken from it is named
           or m.rsplit(".", 1)[-1] in FORBIDDEN_NAMES]
    for node in ast.walk(tree):
        name = node.id if isinstance(node, ast.Name) else node.attr if isinstance(node, ast.Attribute) else None
        if name in FORBIDDEN_NAMES:
            out.append(f"line {node.lineno}: {name}")
    return out


ANALYSIS = sorted((PACKAGE / "analysis").rglob("*.py"))


@pytest.mark.parametrize("path", ANALYSIS, ids=lambda p: module_name(p))
def test_no_analysis_module_runs_the_simulator(path):
    assert solver_uses(path.read_text(), module_name(path), path.name == "__init__.py") == []


@pytest.mark.parametrize("source", [
    "from musclepipe.numerics.solve import simulate",
    "from musclepipe import simulate_batch",
    "import musclepipe as mp\ndf = mp.simulate(1, 100)",
    "from musclepipe.numerics import solve",
    "def f():\n    from musclepipe.numerics.reference import simulate_reference\n",
    "import musclepipe.numerics.kernel",
    "from musclepipe.pipeline import run_sweep",
    "from ..numerics import solve",
])
def test_checker_catches_a_planted_solver_call(source):
    assert solver_uses(source, "musclepipe.analysis.claims") != []


def test_checker_accepts_what_the_analysis_may_use():
    ok = ("from musclepipe.numerics.quantities import ending_point, saturation_point\n"
          "from musclepipe.pipeline import load_run, make_run, expand\nfrom musclepipe import saturation_point\n")
    assert solver_uses(ok, "musclepipe.analysis.claims") == []


@pytest.mark.slow
@pytest.mark.parametrize("spec", [
    dict(model=1, frequency=100, twitch=True, overrides={"pe_damping": 500.0}),
    dict(model=2, frequency=60, duration=5.0),
    dict(model=7, frequency=60, load=5.0, reflex_phase=ReflexPhase.INTEGRATED),
    dict(model=9, frequency=40, load=0.0, overrides=(("ce_initial_length", 0.042433215),)),
])
def test_a_frame_holds_the_bits_of_simulate(source, spec):
    spec = dict(spec)
    m, f, load = spec.pop("model"), spec.pop("frequency"), spec.pop("load", 0.0)
    df = source.frame(m, f, load, **spec)
    overrides = dict(spec.pop("overrides", {}))
    ref = simulate(m, f, load, spec.pop("duration", None), overrides, **spec)
    for col in ref.columns:
        a, b = df[col].to_numpy(), ref[col].to_numpy()
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), col  # bit for bit, NaN columns included
    assert df.attrs["musclepipe"]["parameters"] == ref.attrs["musclepipe"]["parameters"]


def test_a_run_no_config_holds_is_a_one_line_error_naming_the_configs(source):
    with pytest.raises(InputError) as e:
        source.frame(4, 100, 3.0)
    msg = str(e.value)
    assert "\n" not in msg and "model=4 f=100Hz load=3N" in msg and str(THESIS_CONFIG) in msg and "add it" in msg


def test_a_run_not_swept_names_the_config_to_sweep(tmp_path):
    with pytest.raises(InputError) as e:
        RunSource(tmp_path, [THESIS_CONFIG, QUICK_RELEASE_CONFIG]).frame(9, 60, 0.183938)
    assert f"musclepipe sweep {QUICK_RELEASE_CONFIG} --data {tmp_path}" in str(e.value)


@pytest.mark.parametrize("command", [
    ["figures", "--out", "OUT"],
    ["tables", "--claims"],
    ["report", "--out", "OUT"],
    ["quick-release", "--out", "OUT"],
])
def test_every_stage_on_an_empty_data_dir_says_what_to_sweep(tmp_path, command):
    args = [str(tmp_path / "out") if a == "OUT" else a for a in command]
    r = cli_in_process(*args, "--data", str(tmp_path / "empty"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "run `musclepipe sweep " in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()
