"""`musclepipe view FILE --web --port N`: a real rerun child process serves the recording; the link
printed loads it; SIGTERM and SIGINT to `musclepipe view` stop the child (no port left served); a
port in use is a one-line error before anything starts."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request

import pytest

import musclepipe as mp
from musclepipe.analysis.recording import write_recording
from musclepipe.analysis.recording.viewer import free_port, port_answers

ENV = {**os.environ, "CI": "1"}  # no analytics prompt from the rerun CLI


@pytest.fixture(scope="module")
def rrd(tmp_path_factory):
    return write_recording(mp.simulate(4, 100, 5.0, 0.05), tmp_path_factory.mktemp("view") / "m4.rrd")


def start_view(rrd, web: int, grpc: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "musclepipe.cli.main", "view", str(rrd), "--web", "--port", str(web),
                             "--grpc-port", str(grpc)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=ENV)


def first_line(proc: subprocess.Popen, timeout: float) -> str:
    got: list[str] = []
    t = threading.Thread(target=lambda: got.append(proc.stdout.readline()), daemon=True)
    t.start()
    t.join(timeout)
    return got[0] if got else ""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_view_prints_the_link_that_loads_the_recording_and_a_signal_stops_the_servers(rrd, sig):
    web, grpc = free_port(), free_port()
    proc = start_view(rrd, web, grpc)
    try:
        line = first_line(proc, 120)
        url = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        assert line.split() == ["serving", str(rrd), "at", url, "(Ctrl-C", "to", "stop)"], (line, proc.stderr)
        assert port_answers(web) and port_answers(grpc)  # both servers up when the link is printed
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200 and b"wasm" in page.read().lower()
        proc.send_signal(sig)  # to `musclepipe view` only, not its process group
        code = proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert code == 128 + sig or code == 0, code
    deadline = time.monotonic() + 10
    while (port_answers(web) or port_answers(grpc)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not port_answers(web) and not port_answers(grpc)  # the rerun child is gone with them


@pytest.mark.parametrize("taken", ["web", "grpc"])
def test_a_port_in_use_is_one_line_and_exit_2(rrd, taken):
    web, grpc = free_port(), free_port()
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", web if taken == "web" else grpc))
        busy.listen()
        proc = start_view(rrd, web, grpc)
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 2 and out == ""
        port, flag = (web, "--port") if taken == "web" else (grpc, "--grpc-port")
        assert err.count("\n") == 1 and err.startswith(f"error: port {port} (") and flag in err, err
        assert not port_answers(grpc if taken == "web" else web)  # nothing was started


@pytest.mark.parametrize("keep", [0.32, 0.9], ids=["a third", "nine tenths"])
def test_a_truncated_recording_is_refused_in_one_line_before_anything_is_served(rrd, tmp_path, keep):
    """``rerun rrd verify`` before serving: a copy cut short (100 of 311 kB was served without a word)."""
    cut = tmp_path / "cut.rrd"
    raw = rrd.read_bytes()
    cut.write_bytes(raw[:int(len(raw) * keep)])
    web, grpc = free_port(), free_port()
    t0 = time.monotonic()
    proc = start_view(cut, web, grpc)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and out == "", (out, err)
    (line,) = err.splitlines()
    assert line.startswith(f"error: '{cut}' is not a whole recording ({int(len(raw) * keep):,} bytes): "), line
    assert "write it again" in line
    assert time.monotonic() - t0 < 30
    assert not port_answers(web) and not port_answers(grpc)
