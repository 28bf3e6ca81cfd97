"""What a reader sees, checked in a real headless browser (Chromium): `make browser-check`.

1. REPORT.html: a screenshot of its first 16,000 px (``OUT/report-full.png``) cut into
   1200 x 3000 pages (``OUT/report-N.png``: a screenshot at ``#anchor`` comes out blank in headless
   Chromium, so sections are cropped from the tall one), and the text Chromium renders (``--dump-dom``) searched for Markdown
   left unrendered: ``**``, backticks, ``](``, and lines that start with "- ", "* ", "#" or "|".
   Any hit fails the check.
2. The web viewer, driven by selenium (Debian's chromium and chromedriver, software GL:
   SwiftShader): a small recording is written (``OUT/sample.rrd``: Model 1 at five frequencies
   and its b = 0 run, two Model 7 runs, two Model 9 runs), ``musclepipe view FILE --web`` serves
   it on two free ports, the link it prints is opened and screenshotted every 10 s until the plot
   area holds data (``OUT/viewer.png``).  Fails when under 0.5 % of the plot area is drawn in
   saturated colour (the runs' colours; the empty UI is greys, 0.0 %), when no link is printed,
   or when a port is still served 15 s after SIGTERM to ``musclepipe view`` (an orphan rerun).
   Then it clicks the Model 7 and Model 9 tabs (``OUT/viewer-model7.png``, ``-model9.png``).
   What it shows on this machine (rerun 0.41, Chromium 150, 2 loaded cores): Model 1's tab, six
   runs overlaid in six colours with a legend, after 34-85 s; Model 7's nine views with the
   spindle SE length and Ia; Model 9's seven, a black cross at the release in the total length.
3. With ``--rrd FILE`` (``make browser-check`` passes ``reports/thesis.rrd``): the same for that
   file (``OUT/viewer-thesis.png``), reported but not required to show data: the 184-run thesis
   recording's Model 1 tab (16 runs) was drawn after 115 s and 148 s in two tries, but once, on a
   busier machine, no sample had arrived after 469 s (CHANGELOG.md).

Exit status 1 with one line per problem; 0 with the screenshots' paths.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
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


#: The web viewer's window, and the part of it where the views are drawn (CSS px: right of the
#: sources/blueprint panel, left of the selection panel, under the tab bar, above the time panel).
VIEWER_WINDOW = (1600, 1000)
PLOT_BOX = (200, 70, 1290, 690)
#: A pixel is "data" when its colour is saturated (max - min of R, G, B above this): the runs'
#: colours are; the UI's text, grid lines and backgrounds are greys.
CHROMA = 60
#: The fraction of PLOT_BOX in data pixels that counts as plotted data (an empty UI: ~0).
MIN_DATA_FRACTION = 0.005


def data_fraction(png: bytes) -> float:
    """The fraction of :data:`PLOT_BOX` drawn in saturated colour (plotted series, legends' dots)."""
    import io

    import numpy as np
    from PIL import Image

    with Image.open(io.BytesIO(png)) as im:
        box = np.asarray(im.convert("RGB").crop(PLOT_BOX), dtype=np.int16)
    chroma = box.max(axis=2) - box.min(axis=2)
    return float((chroma > CHROMA).mean())


def _driver():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium()
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--hide-scrollbars",
              f"--window-size={VIEWER_WINDOW[0]},{VIEWER_WINDOW[1]}", "--use-angle=swiftshader",
              "--enable-unsafe-swiftshader"):
        opts.add_argument(a)
    driver = shutil.which("chromedriver") or "/usr/bin/chromedriver"
    return webdriver.Chrome(service=Service(driver), options=opts)


#: Where the sample recording's tabs are (CSS px, in VIEWER_WINDOW; their titles are fixed):
#: tab -> (x, y) of its title.  After Model 1's tab is drawn these are clicked and screenshotted.
SAMPLE_TABS = {"model7": (580, 50), "model9": (790, 50)}


def _click(d, x: int, y: int) -> None:
    from selenium.webdriver.common.actions.action_builder import ActionBuilder

    a = ActionBuilder(d)
    a.pointer_action.move_to_location(x, y)
    a.pointer_action.click()
    a.perform()


def screenshot_until_plotted(url: str, png: Path, wait_s: float, poll_s: float = 10.0,
                             tabs: dict[str, tuple[int, int]] | None = None) -> tuple[float, float]:
    """Open ``url`` in headless Chromium (software GL: SwiftShader) and screenshot it every
    ``poll_s`` until the plot area holds data (:func:`data_fraction` at least
    :data:`MIN_DATA_FRACTION`, and within 5 % of the shot before: the views have finished
    drawing) or ``wait_s`` has passed; the last shot is written to ``png``.  Then each of ``tabs``
    is clicked and, 25 s later, screenshotted to ``png``'s name plus ``-<tab>``.  Returns (the data
    fraction of the first shot, seconds it took)."""
    from selenium.common.exceptions import TimeoutException, WebDriverException

    d = _driver()
    t0 = time.monotonic()
    last, shot = -1.0, None
    try:
        d.get(url)
        while time.monotonic() - t0 < wait_s:
            time.sleep(poll_s)
            try:
                shot = d.get_screenshot_as_png()
            except TimeoutException:  # the page is busy ingesting; chromedriver gives up after 10 s
                continue
            frac = data_fraction(shot)
            if frac >= MIN_DATA_FRACTION and abs(frac - last) <= 0.05 * frac:
                break
            last = frac
        took = time.monotonic() - t0
        if shot is not None and data_fraction(shot) >= MIN_DATA_FRACTION:
            for name, (x, y) in (tabs or {}).items():
                _click(d, x, y)
                time.sleep(25)
                png.with_name(f"{png.stem}-{name}.png").write_bytes(d.get_screenshot_as_png())
    except WebDriverException as exc:
        raise RuntimeError(f"chromium/chromedriver failed: {str(exc).splitlines()[0]}") from None
    finally:
        d.quit()
    if shot is None:
        return 0.0, time.monotonic() - t0
    png.write_bytes(shot)
    return data_fraction(shot), took


def sample_recording(path: Path) -> Path:
    """A small recording the web viewer loads in about a minute here: Model 1 at the five
    frequencies plus its b = 0 run (a legend of six runs, the CE-velocity axis robust to the b = 0
    run), two Model 7 runs (Ia) and two Model 9 runs (release markers), every 10th sample."""
    import musclepipe as mp
    from musclepipe.analysis.recording import write_recording

    frames = [mp.simulate(1, f, 0.0, 0.5) for f in (20, 40, 60, 80, 100)]
    frames.append(mp.simulate(1, 100, 0.0, 0.5, overrides={"pe_damping": 0.0}))
    frames += [mp.simulate(7, 40, 10.0, 0.5), mp.simulate(7, 100, 5.0, 0.5)]
    frames += [mp.simulate(9, 100, 1.0, 1.5), mp.simulate(9, 100, 2.0, 1.5)]
    return write_recording(frames, path, every=10)


def check_viewer(rrd: Path, png: Path, wait_s: float, require_data: bool = True,
                 tabs: dict[str, tuple[int, int]] | None = None) -> list[str]:
    """``musclepipe view rrd --web`` on two free ports, its link screenshotted into ``png``
    (:func:`screenshot_until_plotted`); a problem if no data are drawn (``require_data``), if the
    link is missing, or if a port is still served 15 s after SIGTERM to ``musclepipe view``."""
    from musclepipe.analysis.recording.viewer import free_port, port_answers

    web, grpc = free_port(), free_port()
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
        try:
            frac, took = screenshot_until_plotted(m.group(1), png, wait_s, tabs=tabs)
        except RuntimeError as exc:
            problems.append(str(exc))
        else:
            print(f"browser-check: web viewer on {rrd}: {100 * frac:.1f} % of the plot area drawn in data "
                  f"colours after {took:.0f} s ({png})")
            if frac < MIN_DATA_FRACTION and require_data:
                problems.append(f"the web viewer shows no data after {took:.0f} s: {100 * frac:.2f} % of its plot "
                                f"area in data colours (< {100 * MIN_DATA_FRACTION:g} %); see {png}")
    finally:
        view.send_signal(signal.SIGTERM)
        try:
            code = view.wait(15)
        except subprocess.TimeoutExpired:
            view.kill()
            code = None
            problems.append("musclepipe view did not exit within 15 s of SIGTERM")
    deadline = time.monotonic() + 15
    while (port_answers(web) or port_answers(grpc)) and time.monotonic() < deadline:
        time.sleep(0.2)
    for port, what in ((web, "web viewer"), (grpc, "gRPC")):
        if port_answers(port):
            problems.append(f"port {port} ({what}) still served after musclepipe view exited ({code})")
    return problems


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", type=Path, default=Path("reports/REPORT.html"))
    ap.add_argument("--rrd", type=Path, help="also screenshot the web viewer on this recording (reported, not "
                                             "required to show data: see the module docstring)")
    ap.add_argument("--out", type=Path, default=Path("reports/screenshots"))
    ap.add_argument("--viewer-wait", type=float, default=300.0,
                    help="seconds the viewer gets to show data (it is screenshotted every 10 s until it does)")
    a = ap.parse_args()
    if not a.report.is_file():
        print(f"browser-check: no {a.report} (make reproduce writes it)", file=sys.stderr)
        return 1
    a.out.mkdir(parents=True, exist_ok=True)
    problems = check_report(a.report, a.out)
    sample = sample_recording(a.out / "sample.rrd")
    problems += check_viewer(sample, a.out / "viewer.png", a.viewer_wait, tabs=SAMPLE_TABS)
    if a.rrd is not None:
        problems += check_viewer(a.rrd, a.out / f"viewer-{a.rrd.stem}.png", a.viewer_wait, require_data=False)
    for p in problems:
        print(f"browser-check: {p}", file=sys.stderr)
    if not problems:
        print(f"browser-check: {a.report} renders without literal Markdown; screenshots in {a.out}: "
              + ", ".join(sorted(p.name for p in a.out.glob("*.png"))))
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
