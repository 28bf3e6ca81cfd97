"""What a reader sees, checked in a real headless browser (Chromium): `make browser-check`.

1. REPORT.html: a screenshot of its first 16,000 px (``OUT/report-full.png``) cut into
   1200 x 3000 pages (``OUT/report-N.png``: a screenshot at ``#anchor`` comes out blank in headless
   Chromium, so sections are cropped from the tall one), and the text Chromium renders (``--dump-dom``) searched for Markdown
   left unrendered: ``**``, backticks, ``](``, and lines that start with "- ", "* ", "#" or "|".
   Any hit fails the check.
2. With ``--rrd FILE``: ``musclepipe view FILE --web`` on two free ports; the link it prints
   is opened in Chromium (software GL: SwiftShader) and screenshotted after ``--viewer-wait``
   seconds (``OUT/viewer.png``); then SIGTERM goes to ``musclepipe view`` and both ports must be
   closed within 15 s (no orphan rerun serving them).  The wasm viewer keeps a streaming request
   open, so Chromium's ``--virtual-time-budget`` never runs out and ``--screenshot`` alone fires
   at the page's load event, before the wasm has started: the viewer is shown in an iframe of a
   page whose load event a deliberately slow image holds back for ``--viewer-wait`` seconds.
   What it shows on this machine (rerun 0.41, Chromium with SwiftShader, 2 loaded cores): the
   viewer's UI drawn by the software rasterizer, connected to the printed proxy (recording id and
   application id shown) but with 0 rows ingested after 150 s, the same with the page opened
   directly and captured over the DevTools protocol; the check therefore asserts only the link,
   the screenshot and the ports, not the plotted data.

Exit status 1 with one line per problem; 0 with the screenshots' paths.
"""

from __future__ import annotations

import argparse
import http.server
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from html.parser import HTMLParser
from pathlib import Path

MARKS = ("**", "`", "](")
LINE_MARKERS = re.compile(r"^\s*([-*+] |#{1,6} |\|)")
#: The report's screenshot: width, height captured, height of each page cut from it.
WIDTH, TALL, PAGE = 1200, 16000, 3000


def chromium() -> str:
    for name in (os.environ.get("CHROMIUM"), "chromium", "chromium-browser", "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    sys.exit("browser-check: no chromium on PATH (apt-get install chromium)")


def _browser(args: list[str], timeout: float) -> subprocess.CompletedProcess:
    cmd = [chromium(), "--headless", "--no-sandbox", "--disable-dev-shm-usage", "--hide-scrollbars", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


class Text(HTMLParser):
    """The rendered page's visible text, one entry per text node (not inside head/style/script)."""

    def __init__(self, page: str):
        super().__init__(convert_charrefs=True)
        self.nodes: list[str] = []
        self._hidden = 0
        self.feed(page)

    def handle_starttag(self, tag, attrs):
        self._hidden += tag in ("head", "style", "script", "title")

    def handle_endtag(self, tag):
        self._hidden -= tag in ("head", "style", "script", "title")

    def handle_data(self, data):
        if not self._hidden and data.strip():
            self.nodes.append(data)


def literal_markdown(dom: str) -> list[str]:
    """Markdown left as text in the DOM Chromium rendered."""
    found = []
    for node in Text(dom).nodes:
        for mark in MARKS:
            if mark in node:
                found.append(f"{mark!r} in text: {node.strip()[:90]!r}")
        for line in node.splitlines():
            if LINE_MARKERS.match(line):
                found.append(f"line starts with a Markdown marker: {line.strip()[:90]!r}")
    return found


def check_report(html: Path, out: Path) -> list[str]:
    url = html.resolve().as_uri()
    problems = []
    dom = _browser(["--dump-dom", url], 120)
    if dom.returncode != 0 or "<body" not in dom.stdout:
        return [f"chromium --dump-dom {html} failed: {dom.stderr.strip().splitlines()[-1:]}"]
    problems += literal_markdown(dom.stdout)
    png = out / "report-full.png"
    r = _browser([f"--screenshot={png}", f"--window-size={WIDTH},{TALL}", url], 180)
    if r.returncode != 0 or not png.is_file():
        return problems + [f"no screenshot of {html}: {r.stderr.strip().splitlines()[-1:]}"]
    from PIL import Image  # matplotlib's dependency

    with Image.open(png) as im:
        for i, top in enumerate(range(0, im.height, PAGE), start=1):
            im.crop((0, top, WIDTH, min(top + PAGE, im.height))).save(out / f"report-{i}.png")
    return problems


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _answers(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def _delayed_page(target: str, wait_s: float) -> http.server.ThreadingHTTPServer:
    """A page showing ``target`` in a full-window iframe whose load event comes after ``wait_s``."""
    gif = bytes.fromhex("47494638396101000100800000000000ffffff21f90401000000002c00000000010001000002024401003b")

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            if self.path.startswith("/slow"):
                time.sleep(wait_s)
                body, kind = gif, "image/gif"
            else:
                body = (f"<!doctype html><body style='margin:0'><iframe src='{target}' "
                        "style='border:0;width:100vw;height:100vh'></iframe>"
                        "<img src='/slow' style='display:none'></body>").encode()
                kind = "text/html"
            self.send_response(200)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def check_viewer(rrd: Path, out: Path, wait_s: float) -> list[str]:
    web, grpc = _free_port(), _free_port()
    exe = Path(sys.executable).with_name("musclepipe")
    view = subprocess.Popen([str(exe), "view", str(rrd), "--web", "--port", str(web), "--grpc-port", str(grpc)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            env={**os.environ, "CI": "1"})
    problems = []
    try:
        line = view.stdout.readline()
        m = re.search(r"(http://\S+\?url=\S+)", line)
        if not m:
            return [f"musclepipe view printed no link that loads the recording: {line.strip()!r}"]
        server = _delayed_page(m.group(1), wait_s)
        png = out / "viewer.png"
        r = _browser([f"--screenshot={png}", "--window-size=1600,1000", "--use-gl=angle", "--use-angle=swiftshader",
                      "--enable-unsafe-swiftshader", f"http://127.0.0.1:{server.server_port}/"], wait_s + 180)
        server.shutdown()
        if r.returncode != 0 or not png.is_file():
            problems.append(f"no screenshot of the web viewer: {r.stderr.strip().splitlines()[-1:]}")
    finally:
        view.send_signal(signal.SIGTERM)
        try:
            code = view.wait(15)
        except subprocess.TimeoutExpired:
            view.kill()
            code = None
            problems.append("musclepipe view did not exit within 15 s of SIGTERM")
    deadline = time.monotonic() + 15
    while (_answers(web) or _answers(grpc)) and time.monotonic() < deadline:
        time.sleep(0.2)
    for port, what in ((web, "web viewer"), (grpc, "gRPC")):
        if _answers(port):
            problems.append(f"port {port} ({what}) still served after musclepipe view exited ({code})")
    return problems


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", type=Path, default=Path("reports/REPORT.html"))
    ap.add_argument("--rrd", type=Path, help="also screenshot the web viewer on this recording")
    ap.add_argument("--out", type=Path, default=Path("reports/screenshots"))
    ap.add_argument("--viewer-wait", type=float, default=90.0, help="seconds the viewer gets to load before its screenshot")
    a = ap.parse_args()
    if not a.report.is_file():
        print(f"browser-check: no {a.report} (make reproduce writes it)", file=sys.stderr)
        return 1
    a.out.mkdir(parents=True, exist_ok=True)
    problems = check_report(a.report, a.out)
    if a.rrd is not None:
        problems += check_viewer(a.rrd, a.out, a.viewer_wait)
    for p in problems:
        print(f"browser-check: {p}", file=sys.stderr)
    if not problems:
        print(f"browser-check: {a.report} renders without literal Markdown; screenshots in {a.out}: "
              + ", ".join(sorted(p.name for p in a.out.glob("*.png"))))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
