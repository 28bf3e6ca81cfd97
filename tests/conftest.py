import os

# One BLAS thread per test process, set before numpy is first imported (its OpenBLAS reads this at
# load; the CLI processes the tests start inherit it).  The suite runs two pytest-xdist workers on
# two cores and the identify fits run their starts in threads: OpenBLAS's own threads on top of
# these oversubscribe the cores, and its waiting threads spin (docs/performance.md, test suite).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import contextlib
import functools
import signal
import subprocess
import sys
import warnings

import pytest
from typer.testing import CliRunner

import musclepipe as mp
from musclepipe.analysis.runs import FIGURES_CONFIG, QUICK_RELEASE_CONFIG, THESIS_CONFIG, RunSource

# Ctrl-C as a terminal delivers it.  A shell starts a background job (`make test &`, a CI runner
# without job control) with SIGINT ignored, Python then installs no KeyboardInterrupt handler,
# and the processes the tests start inherit the ignored signal: the tests of what Ctrl-C does
# would test nothing.  A handler here is reset to the default in every child at exec.
signal.signal(signal.SIGINT, signal.default_int_handler)

#: The slow tests of files whose own marks are still to come (a prefix of each test's node id):
#: what ``@pytest.mark.slow`` says in the other files.
SLOW_ELSEWHERE = (
    "tests/test_activation.py::test_step_from_rest_reaches_one_minus_one_over_e_at_tau_act",
    "tests/test_activation.py::test_energy_balance_with_excitation",
    "tests/test_identify.py::test_hidden_",
    "tests/test_identify.py::test_outputs_and_cli",
    "tests/test_identify.py::test_structure_mismatch_warns",
    "tests/test_identify.py::test_data_path_thesis_runs_cli",
    "tests/test_identify_departures.py::",  # its module fixture fits four hidden muscles, two at a time
    "tests/test_identify_design.py::test_designed_protocol_on_a_hidden_muscle",
    "tests/test_identify_design.py::test_hill_form_recovers_a_hidden_hill_curve",
    "tests/test_identify_design.py::test_cli_small_search_writes_everything",
    "tests/test_identify_design.py::test_sweep_the_designed_config_and_identify_it",
    "tests/test_limits.py::test_a_long_kernel_call_honours_sigint_within_a_second",
    "tests/test_limits.py::test_run_stops_on_",
)


#: ``make test`` runs the suite on two pytest-xdist workers with ``--dist loadgroup``: the tests of
#: one ``xdist_group`` run on one worker, in order.  The session's sweep (``swept``) is one group, so
#: it is made once; so is each of these files, whose module-scoped fixtures (a sweep, a fit, a wheel)
#: would otherwise be built on both workers, and again whenever another file's test ran between two
#: of theirs.
MODULE_GROUPS = (
    "tests/test_activation.py",  # its tests compile the three excitation kernels: each once
    "tests/test_analysis.py", "tests/test_damaged_pages.py", "tests/test_figures.py", "tests/test_frames.py",
    "tests/test_identify.py", "tests/test_identify_departures.py", "tests/test_identify_design.py",
    "tests/test_identify_rig.py", "tests/test_integrity.py", "tests/test_packaging.py", "tests/test_quickrelease.py",
    "tests/test_quickrelease_roundtrip.py", "tests/test_recording.py", "tests/test_report.py",
    "tests/test_sensitivity.py",
)
#: Tests that serve or join ports on 127.0.0.1 (a Dask cluster, the rerun viewer), and tests that
#: signal or kill the processes they start and bound how soon these end: one group, so that no two
#: of them run at once (a port one frees is never another one's by chance, and no two sweeps of
#: ``--jobs 2`` share the cores while a test times an exit).  Their time is mostly waiting, so
#: the other worker's computing beside them costs little.
PROCESS_GROUP = (
    "tests/test_cluster.py", "tests/test_view_command.py", "tests/test_sweep_signals.py", "tests/test_sweep_kill.py",
    "tests/test_sweep_run.py::test_dask_local_cluster_and_scheduler_from_the_command_line",
    "tests/test_sweep_run.py::test_same_results_bit_for_bit_whatever_the_executor_and_chunking",
    "tests/test_limits.py::test_a_long_kernel_call_honours_sigint_within_a_second", "tests/test_limits.py::test_run_stops_on_",
    "tests/test_identify_limits.py::test_cancel_all_stops_a_kernel_call_in_another_thread",
    "tests/test_identify_limits.py::test_identify_stops_on_a_signal_within_seconds_whichever_thread_is_busy",
    "tests/test_stream.py::test_a_streamed_run_stops_on_a_signal_and_leaves_nothing",
    "tests/test_sweep_scale.py::test_a_sweep_over_inline_runs_writes_its_record_as_parquet_and_resumes_after_kill_9",
    "tests/test_sweep_scale.py::test_ctrl_c_while_a_million_runs_are_surveyed_stops_at_once_and_leaves_nothing",
    "tests/test_sweep_limits.py::test_a_huge_grid_is_counted_not_expanded_and_refused_in_a_second",
)


def pytest_sessionstart(session):
    """Under pytest-xdist, the controller compiles every kernel variant into numba's on-disk cache
    (two processes) before the workers start: otherwise both workers, and the session sweep's
    processes, compile the same variants at once at the start."""
    if getattr(session.config.option, "numprocesses", None) and not hasattr(session.config, "workerinput"):
        from musclepipe.numerics.warmup import compile_all

        compile_all(jobs=2)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.nodeid.startswith(SLOW_ELSEWHERE):
            item.add_marker(pytest.mark.slow)
        if "swept" in item.fixturenames:  # the closure: `source` and the module fixtures built on it too
            item.add_marker(pytest.mark.xdist_group("swept"))
        elif item.nodeid.startswith(PROCESS_GROUP):
            item.add_marker(pytest.mark.xdist_group("processes"))
        elif item.nodeid.startswith(MODULE_GROUPS):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::")[0]))
    if hasattr(config, "workerinput"):
        # On xdist workers the slow tests come first (a stable sort: each file's order holds within
        # a tier): the scheduler hands out the groups, largest first, then single tests in this
        # order, so no long test is left to run alone on one worker at the end.
        items.sort(key=lambda item: item.get_closest_marker("slow") is None)


def cli_in_process(*args, cwd=None, env=None, input=None) -> subprocess.CompletedProcess:
    """``musclepipe ARGS`` run in this process as the console script runs it (``main``: run_app's
    one-line usage errors and its exit codes), its stdout and stderr apart; the shape of
    ``subprocess.run(..., capture_output=True, text=True)``.  For what needs no process of its
    own: signals, kill -9, start-up time and a terminal still take ``subprocess``."""
    from musclepipe.cli.main import app
    from musclepipe.cli.options import run_app

    argv, showwarning = sys.argv, warnings.showwarning
    with CliRunner().isolation(input=input, env=env) as (out, err, _), contextlib.chdir(cwd or os.getcwd()):
        sys.argv = ["musclepipe", *map(os.fsdecode, args)]
        try:
            code = run_app(lambda **kw: app(prog_name="musclepipe", **kw))  # as the console script names itself
        except SystemExit as exc:  # a command's own sys.exit
            code = exc.code if isinstance(exc.code, int) else 1
        finally:
            sys.argv, warnings.showwarning = argv, showwarning
            sys.stdout.flush()
            sys.stderr.flush()
        return subprocess.CompletedProcess(list(args), code, out.getvalue().decode(), err.getvalue().decode())


#: Every config the analysis stages read (`make reproduce` sweeps them all into one data directory).
ANALYSIS_CONFIGS = (THESIS_CONFIG, QUICK_RELEASE_CONFIG, FIGURES_CONFIG)


@functools.lru_cache(maxsize=None)
def _run(model, frequency, load=0.0, duration=None, overrides=(), **kw):
    return mp.simulate(model, frequency, load, duration, dict(overrides), **kw)


@pytest.fixture(scope="session")
def run():
    """Cached simulate(): overrides as a tuple of (name, value) pairs."""
    return _run


@pytest.fixture(scope="session")
def swept(tmp_path_factory):
    """One data directory swept through the real `musclepipe sweep` with every config the analysis
    stages read (~300 runs, a few seconds), shared by the whole session."""
    d = tmp_path_factory.mktemp("swept")
    for config in ANALYSIS_CONFIGS:
        r = subprocess.run([sys.executable, "-m", "musclepipe.cli.main", "sweep", str(config), "--data", str(d),
                            "--jobs", "2"], capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stderr
    return d


@pytest.fixture(scope="session")
def source(swept):
    """The analysis stages' RunSource over the session's swept data directory (frames cached)."""
    return RunSource(swept, ANALYSIS_CONFIGS)


@pytest.fixture(scope="session")
def table_row():
    """The one row of a quick-release table for (method, frequency), asserting there is one."""
    def row(table, method, f):
        r = table[(table.method == method) & (table.frequency_hz == f)]
        assert len(r) == 1, (method, f)
        return r.iloc[0]
    return row
