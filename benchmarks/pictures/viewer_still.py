"""A still of the Rerun web viewer on recordings, for the docs' pictures
(``docs/viewer_compare.png``): the recordings are served with ``rerun --serve-web`` and the
page is rendered in headless Chromium through Playwright, after it has had time to load
them (software rendering on a CPU machine is slow).

    pip install -e '.[stills]'   # Playwright only: Chromium comes from the system
    python benchmarks/pictures/viewer_still.py A.rrd B.rrd --out docs/viewer_compare.png \
        [--wait 60] [--click X,Y ...] [--chromium /usr/bin/chromium]

``--click X,Y`` clicks there first, in page pixels (the viewer draws on a canvas, so its
tabs have no text to find; ``docs/viewer_compare.png`` clicked the recordings panel's
button and the *run* tab). Not used by the tests: a development tool.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import time
from pathlib import Path

CHROMIUM_FLAGS = ["--no-sandbox", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--use-gl=angle", "--use-angle=swiftshader",
                  "--enable-unsafe-swiftshader"]
"""Headless on a machine with no GPU and a closed network: software WebGL, and no calls
home that the network would refuse."""
SETTLE_EVERY_S = 10.0
VIEWER = "http://127.0.0.1:9090?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A9876%2Fproxy"


def take_still(recordings: list[str], out: str, wait: float = 60.0,
               clicks: tuple[tuple[float, float], ...] = (), chromium: str = "/usr/bin/chromium",
               size: tuple[int, int] = (1600, 1000), settle_max: float = 300.0) -> None:
    """Serve ``recordings`` with the web viewer, give it ``wait`` seconds to load them,
    click each of ``clicks`` (page pixels) in turn and write the page to ``out`` (PNG) once
    two screenshots ``SETTLE_EVERY_S`` apart are the same (at most ``settle_max`` seconds
    more)."""
    from playwright.sync_api import sync_playwright

    from ompp.cli.view import rerun_executable
    server = subprocess.Popen([rerun_executable(), *map(str, recordings), "--bind",
                               "127.0.0.1", "--serve-web"], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        time.sleep(5)
        if server.poll() is not None:
            raise SystemExit("rerun --serve-web exited: is another viewer on ports 9090 and "
                             "9876?")
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_FLAGS)
            page = browser.new_page(viewport={"width": size[0], "height": size[1]})
            page.goto(VIEWER)
            time.sleep(wait)
            for x, y in clicks:
                page.mouse.click(x, y)
                time.sleep(5)
            # the viewer streams a recording in and follows it as it comes: taken before
            # it has all of it, a still shows an early step with views still empty. Wait
            # until the page stops changing (software rendering on a busy CPU can take
            # longer than the 30 s default for one screenshot).
            last, waited = None, 0.0
            while True:
                shot = page.screenshot(timeout=180_000)
                if shot == last or waited >= settle_max:
                    break
                last = shot
                time.sleep(SETTLE_EVERY_S)
                waited += SETTLE_EVERY_S
            Path(out).write_bytes(shot)
            browser.close()
    finally:
        # the rerun command may start the viewer as a child of its own: end the group
        # (already gone when it exited at once: the error above says why)
        try:
            os.killpg(server.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        server.wait()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recordings", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--wait", type=float, default=60.0, help="seconds to let it load")
    ap.add_argument("--click", action="append", default=[], metavar="X,Y",
                    help="a point to click first (repeatable, in order)")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--size", default="1600x1000")
    args = ap.parse_args()
    clicks = tuple(tuple(float(v) for v in c.split(",")) for c in args.click)
    size = tuple(int(v) for v in args.size.split("x"))
    take_still(args.recordings, args.out, args.wait, clicks, args.chromium, size)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
