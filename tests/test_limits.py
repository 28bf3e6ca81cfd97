"""Limits stated and checked before any work, signals honoured in a kernel call: ``duration=1e6``
is refused before it allocates, 10^5 two-second runs before they compute, ``substeps=1e30`` in one
line, and a kernel call with 10^6 substeps stops on SIGINT.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

import musclepipe as mp
from musclepipe import InputError, RunSpec
from musclepipe.numerics import limits


@pytest.fixture
def budget(monkeypatch):
    def set_budget(value: str) -> None:
        monkeypatch.setenv(limits.BUDGET_ENV, value)
    return set_budget


def test_a_duration_beyond_memory_is_refused_with_the_estimate(budget):
    budget("12G")
    t = time.perf_counter()
    with pytest.raises(InputError) as e:
        mp.simulate(1, 100, duration=1e6)
    assert time.perf_counter() - t < 1.0  # before any allocation
    # 1e10 samples x (19 columns + time) x 8 bytes
    assert str(e.value).startswith("duration 1e+06 s needs 1.6 TB for 20 columns of 1e+10 samples; the budget is 12.9 GB")
    assert "fewer columns" in str(e.value)


def test_the_budget_is_what_the_environment_says(budget):
    budget("10M")  # 10 MiB: 1 s of all columns (1.6 MB) fits, 10 s (16 MB + 1.3 MB of kernel work) does not
    assert len(mp.simulate(1, 100, duration=1.0)) == 10001
    with pytest.raises(InputError, match=r"needs 17.3 MB for 20 columns of 1e\+05 samples; the budget is 10.5 MB"):
        mp.simulate(1, 100, duration=10.0)
    # fewer columns, as the message says
    assert len(mp.simulate(1, 100, duration=10.0, columns=["se_force_N"])) == 100001
    budget("lots")
    with pytest.raises(InputError, match=limits.BUDGET_ENV):
        mp.simulate(1, 100, duration=0.01)


def test_the_default_budget_is_a_share_of_available_memory(monkeypatch):
    monkeypatch.delenv(limits.BUDGET_ENV, raising=False)
    with open("/proc/meminfo") as fh:
        avail = next(int(line.split()[1]) * 1024 for line in fh if line.startswith("MemAvailable:"))
    assert abs(limits.memory_budget() - limits.BUDGET_FRACTION * avail) < 0.2 * avail


def test_a_batch_whose_results_cannot_fit_is_refused_before_it_runs(budget):
    budget("12G")
    specs = [RunSpec(100, i * 1e-5) for i in range(100_000)]
    t = time.perf_counter()
    with pytest.raises(InputError, match=r"^100000 runs of 2 s needs 320 GB for 20 columns"):
        mp.simulate_batch(4, specs)
    assert time.perf_counter() - t < 30  # the check, not the runs (which take ~20 min)


def test_a_batch_that_fits_still_runs_in_chunks(budget):
    budget("64M")
    results = mp.simulate_batch(1, [RunSpec(100, 0.0)] * 40, duration=0.5, columns=["se_force_N"])
    assert all(r.frame is not None and len(r.frame) == 5001 for r in results)


def test_filter_taps_count_in_the_kernels_working_memory(budget):
    budget("1G")
    with pytest.raises(InputError, match="filter rings"):
        mp.simulate(1, 100, duration=0.01, overrides={"filter_taps": 1e12})


def test_substeps_have_an_upper_bound_with_a_reason():
    with pytest.raises(InputError, match=r"^substeps 1e\+30 exceeds the maximum 1e\+06 .*round-off"):
        mp.simulate(1, 100, duration=0.01, substeps=1e30)
    with pytest.raises(InputError, match="steps per sample interval"):
        mp.simulate(1, 100, duration=0.01, overrides={"muscle_mass": 1e-300})  # auto_substeps: 2e298


def test_a_long_kernel_call_honours_sigint_within_a_second():
    # 500 intervals of 1e6 steps: ~50 s of work; the signal comes after 1 s
    timer = threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT))
    t = time.perf_counter()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        mp.simulate(1, 100, duration=0.05, substeps=1_000_000)
    assert time.perf_counter() - t < 6.0
    # the kernel stopped too: nothing computes behind the caller's back
    assert not [th for th in threading.enumerate() if th.name == "musclepipe-kernel" and th.is_alive()]
    # and the next call is unaffected
    assert len(mp.simulate(1, 100, duration=0.01)) == 101


CHILD = ("import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "  # as in a terminal
         "from musclepipe.cli.main import main; main()")


@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_run_stops_on_a_signal_with_one_line_and_nothing_written(tmp_path, sig, code, word):
    out = tmp_path / "x.parquet"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, "run", "-m", "1", "-f", "100", "-T", "1", "--substeps",
                             "1000000", "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)  # in the kernel by now (~1000 s of work)
    proc.send_signal(sig)
    try:
        stdout, stderr = proc.communicate(timeout=15)
    finally:
        proc.kill()
    assert proc.returncode == code
    assert stderr == f"error: {word}: stopped, nothing was written\n"
    assert stdout == ""
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("signals, code", [((signal.SIGINT, signal.SIGINT), 130),
                                           ((signal.SIGINT, signal.SIGTERM, signal.SIGINT), 130)],
                         ids=["2xSIGINT", "SIGINT-SIGTERM-SIGINT"])
def test_run_stops_on_a_burst_of_signals_with_one_exit_code(tmp_path, signals, code):
    """A second (third) signal 0.05 s after the first must neither kill the command (-2, -15) nor
    raise a traceback while the run's files are removed: the first one decides the exit."""
    out = tmp_path / "x.parquet"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, "run", "-m", "1", "-f", "100", "-T", "1", "--substeps",
                             "1000000", "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)
    for sig in signals:
        proc.send_signal(sig)
        time.sleep(0.05)
    try:
        stdout, stderr = proc.communicate(timeout=15)
    finally:
        proc.kill()
    assert proc.returncode == code, stderr
    assert stderr == "error: interrupted: stopped, nothing was written\n"
    assert list(tmp_path.iterdir()) == []
