"""``identify`` bounded and stoppable.

The trial length, the memory of the fit's largest simulation and its RK4 work are refused
before any simulation, in one line naming the limit and how to raise it (two 1000-s trials, or a
prior with ``se_stiffness`` 1e12).  SIGINT / SIGTERM end the command within a second or so with
130 / 143, whichever of the fit's threads is busy.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from musclepipe.cli.main import app

CHILD = ("import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "  # as in a terminal
         "from musclepipe.cli.main import main; main()")


def write_trials(path: Path, seconds: float) -> Path:
    """Two trials at 1 kHz held 0.75 s then released (the numbers need not be a muscle's: the
    limits and the signals are about the size of the work)."""
    parts = []
    for name, load in (("a", 2.0), ("b", 6.0)):
        t = np.arange(0.0, seconds, 1e-3)
        parts.append(pd.DataFrame({"trial": name, "frequency_hz": 100, "load_N": load, "release_time_s": 0.75,
                                   "time_s": t, "total_length_mm": np.where(t < 0.75, 100.0, 99.0 - t),
                                   "force_N": np.where(t < 0.75, 12.0, load)}))
    pd.concat(parts).to_parquet(path)
    return path


def identify(*args, env=None):
    t0 = time.perf_counter()
    r = CliRunner().invoke(app, ["identify", *map(str, args)], env=env)
    return r, time.perf_counter() - t0


def one_error_line(r) -> str:
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    assert r.stdout == ""
    (line,) = r.stderr.splitlines()
    assert line.startswith("error: ")
    return line


def test_a_trial_longer_than_the_limit_is_refused_before_any_work(tmp_path):
    trials = write_trials(tmp_path / "t.parquet", 20.0)
    r, seconds = identify(trials, "--out", tmp_path / "out")
    assert r.exit_code == 2 and seconds < 10
    line = one_error_line(r)
    assert "trial 'a' lasts 20 s" in line and "at most 10 s" in line and "MUSCLEPIPE_IDENTIFY_MAX_TRIAL_S" in line
    assert not (tmp_path / "out").exists()


def test_a_fit_beyond_the_memory_budget_is_refused_before_any_work(tmp_path):
    trials = write_trials(tmp_path / "t.parquet", 20.0)
    r, seconds = identify(trials, "--out", tmp_path / "out",
                          env={"MUSCLEPIPE_IDENTIFY_MAX_TRIAL_S": "100", "MUSCLEPIPE_MEMORY_BUDGET": "200M"})
    assert r.exit_code == 2 and seconds < 10
    line = one_error_line(r)
    # 2 starts x (40 runs x 3 columns x 199,992 samples x 8 B = 192 MB, and the Jacobian's
    # 2 x 40,000 rows x 20 columns x 8 B held 3 times = 38 MB) = 461 MB > 200 MiB
    assert "the fit needs 461 MB" in line and "the budget is 210 MB" in line, line
    assert "MUSCLEPIPE_MEMORY_BUDGET" in line and "--starts" in line


@pytest.mark.parametrize("prior", ["[fixed]\nse_stiffness = 1e12\n", "[free.se_stiffness]\nnominal = 1e12\n"],
                         ids=["fixed", "free"])
def test_a_prior_whose_substeps_explode_is_refused_before_any_work(tmp_path, prior):
    trials = write_trials(tmp_path / "t.parquet", 1.0)
    (tmp_path / "p.toml").write_text(prior)
    r, seconds = identify(trials, "--prior", tmp_path / "p.toml", "--out", tmp_path / "out")
    assert r.exit_code == 2 and seconds < 10
    line = one_error_line(r)
    assert "RK4 lane-steps" in line and "the limit is 1e+08" in line and "MUSCLEPIPE_IDENTIFY_MAX_STEPS" in line
    substeps = int(line.split(" RK4 substeps a sample")[0].rsplit(" ", 1)[1])
    assert substeps > 1000  # what se_stiffness 1e12 asks for (1 with the thesis's 1500 N/m)


def test_the_designed_protocol_is_well_within_the_limits():
    """The limits refuse what is far beyond the method's use, not the protocols it is meant for."""
    import tomllib

    from musclepipe.studies.identify import default_prior
    from musclepipe.studies.identify.limits import MAX_STEPS, check
    from musclepipe.studies.identify.trials import Trial

    cfg = tomllib.loads((Path(__file__).parents[1] / "configs" / "identify-protocol.toml").read_text())["sweep"]
    trials = []
    for i, g in enumerate(cfg["grid"]):
        t = np.arange(0.0, g["duration"], 1e-3)
        trials += [Trial(f"{i}-{j}", 100, load, cfg["release_time"], t, np.zeros(t.size), np.zeros(t.size))
                   for j, load in enumerate(g["loads"])]
    p = check(trials, default_prior(), starts=2)
    assert p.steps < MAX_STEPS / 10 and p.substeps <= 2


def test_cancel_all_stops_a_kernel_call_in_another_thread():
    import musclepipe as mp
    from musclepipe.numerics import watch

    mp.simulate(1, 100, duration=0.01)  # compiled (cached) before the clock starts
    failure: list[BaseException] = []

    def work():
        try:
            mp.simulate(1, 100, duration=1.0, substeps=1_000_000)  # ~1000 s of work
        except BaseException as exc:  # noqa: BLE001
            failure.append(exc)

    t = threading.Thread(target=work, daemon=True)
    t.start()
    time.sleep(1.0)
    t0 = time.perf_counter()
    watch.cancel_all()
    try:
        t.join(10)
        assert not t.is_alive() and time.perf_counter() - t0 < 3.0
        assert len(failure) == 1 and isinstance(failure[0], watch.Cancelled)
        with pytest.raises(watch.Cancelled):  # refused while cancelled ...
            mp.simulate(1, 100, duration=0.01)
    finally:
        watch.reset()
    assert len(mp.simulate(1, 100, duration=0.01)) == 101  # ... and allowed again after reset


@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_identify_stops_on_a_signal_within_seconds_whichever_thread_is_busy(tmp_path, sig, code, word):
    import musclepipe as mp

    mp.simulate(9, 100, duration=0.01)  # Model 9's kernel compiled into the cache first
    trials = write_trials(tmp_path / "t.parquet", 1.0)
    (tmp_path / "p.toml").write_text("[fixed]\nse_stiffness = 1e12\n")  # slow: ~1150 substeps a sample
    env = {"MUSCLEPIPE_IDENTIFY_MAX_STEPS": "1e12", "PATH": "/usr/bin:/bin"}
    proc = subprocess.Popen([sys.executable, "-c", CHILD, "identify", str(trials), "--prior", str(tmp_path / "p.toml"),
                             "--out", str(tmp_path / "out")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    time.sleep(8.0)  # in the fit by now: its two starts in two threads, each in a kernel call
    assert proc.poll() is None, proc.communicate()
    t0 = time.perf_counter()
    proc.send_signal(sig)
    try:
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        proc.kill()
    elapsed = time.perf_counter() - t0
    assert proc.returncode == code, stderr[-2000:]
    assert stderr == f"error: {word}: stopped, nothing was written\n" and stdout == ""
    assert elapsed < 5.0, elapsed
    assert not (tmp_path / "out").exists()


def test_an_interrupted_watched_call_returns_only_after_its_kernel_thread_ended():
    """``call_watched`` waits for the stopped worker before the exception goes on.  It waited
    with ``Thread.join``, and an interrupted join marks a live thread stopped (bpo-45274), so the
    wait ended at once while the kernel still ran."""
    import numpy as np

    from musclepipe.numerics import watch

    stop = np.zeros(1, dtype=np.int64)
    ended: list[float] = []

    def kernel():  # stops at its "next sample hit", 0.3 s after the flag is set
        while stop[0] == 0:
            time.sleep(0.005)
        time.sleep(0.3)
        ended.append(time.perf_counter())

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGALRM, interrupt)
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.3)
        with pytest.raises(KeyboardInterrupt):
            watch.call_watched(kernel, stop, steps=1e12)
        returned = time.perf_counter()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    assert ended and ended[0] <= returned, "call_watched returned while its kernel thread still ran"


def test_the_fit_runs_one_blas_thread(monkeypatch):
    """Its starts run in threads of their own, so each least-squares step gets one BLAS thread
    (OpenBLAS's own beside them only spin), whatever the process allows outside ``identify``."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from musclepipe.studies.identify import fit
    from musclepipe.studies.identify.synthetic import hidden_muscle, thesis_trials

    seen = []

    class Stop(Exception):
        pass

    def record(*args, **kwargs):
        seen.extend(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")
        raise Stop

    rng = np.random.default_rng(3)
    trials = thesis_trials(hidden_muscle(rng), rng, fractions=(0.3, 0.6), duration=1.05)
    monkeypatch.setattr(fit, "_fit", record)
    with threadpool_limits(2, user_api="blas"):
        outside = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
        with pytest.raises(Stop):
            fit.identify(trials, starts=2)
    assert seen and set(seen) == {1} and max(outside) == 2
