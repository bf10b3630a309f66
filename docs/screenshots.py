"""Screenshots of the demo in the Rerun web viewer, made headless (for README and docs/).

For each sim time T, records a fresh run of scenarios/straightaway.yaml that ends at T (the
simulation is deterministic, so it is the demo up to T) with the stored layout, except that
the time cursor follows the latest data and the map camera is fixed over the car (the
stored layout tracks the car; a fixed camera makes the pictures repeatable), serves it with
the Rerun web viewer on loopback, opens it in headless Chromium (software WebGL) and saves
a PNG:

    python docs/screenshots.py [--out docs] [--times 8.5 14.5]

Needs Debian's chromium (``apt-get install chromium``) and the ``playwright`` package
(``pip install playwright``; its own browser download is not needed: it drives
/usr/bin/chromium). Nothing leaves the machine: the viewer binds 127.0.0.1 and Chromium runs
with background networking off.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--use-gl=angle",
    "--use-angle=swiftshader",  # software WebGL
    "--enable-unsafe-swiftshader",
]
VIEWPORT = {"width": 1600, "height": 900}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def record_demo(out_dir: Path, until_s: float) -> Path:
    """The demo up to ``until_s``, with a layout for a picture at its end: the time cursor at
    the latest data and the map camera over the car's last pose."""
    import math

    from sbamp_twin.recording.rerun import RerunRecorder
    from sbamp_twin.recording.rerun_layout import FOLLOW_BOX, default_blueprint
    from sbamp_twin.runtime.sim_runner import SimRun
    from sbamp_twin.scenario import load_scenario

    class ScreenshotRecorder(RerunRecorder):
        def final_blueprint(self):  # type: ignore[no-untyped-def]
            x, y, theta = self.car_pose or (0.0, 0.0, 0.0)
            (x0, _, _), (x1, _, _) = FOLLOW_BOX  # frame it as the follow tab does
            d = 0.5 * (x0 + x1)
            ahead = (x + d * math.cos(theta), y + d * math.sin(theta))
            return default_blueprint(start=ahead, track_car=False, play_state="following")

    scenario = load_scenario(ROOT / "scenarios" / "straightaway.yaml")
    out_dir.mkdir(parents=True, exist_ok=True)
    SimRun(scenario.with_overrides(duration_s=until_s), ScreenshotRecorder(out_dir)).run()
    return out_dir / "recording.rrd"


@contextlib.contextmanager
def web_viewer(rrd: Path):
    """Serve ``rrd`` with the Rerun web viewer on loopback; yields the viewer's URL and the
    data source URL, and stops the viewer afterwards."""
    exe = shutil.which("rerun")
    cmd = [exe] if exe else [sys.executable, "-m", "rerun"]
    http, grpc = free_port(), free_port()
    proc = subprocess.Popen(
        [*cmd, "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(http),
         "--port", str(grpc), "--renderer", "webgl", str(rrd)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        # The `rerun` launcher runs the viewer binary as its own child: give both a process
        # group, so stopping the group leaves no orphaned server behind.
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{http}/", timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError("the Rerun web viewer did not start") from None
                time.sleep(0.5)
        yield f"http://127.0.0.1:{http}/", f"rerun+http://127.0.0.1:{grpc}/proxy"
    finally:
        _stop_group(proc)


def _stop_group(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM the viewer's process group, SIGKILL it if it has not gone within 10 s."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        try:
            proc.wait(timeout=10)
            return
        except subprocess.TimeoutExpired:
            continue


def shoot(rrd: Path, path: Path, settle_s: float, max_wait_s: float = 300.0) -> Path:
    from PIL import Image
    from playwright.sync_api import sync_playwright

    with web_viewer(rrd) as (viewer, source), sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS)
        try:
            page = browser.new_page(viewport=VIEWPORT)
            page.goto(viewer + "?url=" + urllib.parse.quote(source, safe=""))
            time.sleep(settle_s)  # load the recording and draw (software renderer)
            # Loading streams the data in: wait until two shots 5 s apart are the same.
            png, deadline = b"", time.monotonic() + max_wait_s
            while True:
                shot = page.screenshot(timeout=180_000)
                if shot == png or time.monotonic() > deadline:
                    break
                png = shot
                time.sleep(5.0)
        finally:
            browser.close()
    img = Image.open(io.BytesIO(shot)).convert("RGB")
    # Palette PNG: a UI of flat colours stays sharp at a fraction of the bytes.
    img.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs", help="where the PNGs go")
    ap.add_argument("--times", type=float, nargs="+", default=[8.5, 14.5],
                    help="sim times (s) to show")
    ap.add_argument("--settle", type=float, default=15.0,
                    help="seconds to let the viewer load and draw before the shot")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for t in args.times:
            rrd = record_demo(Path(tmp) / f"demo_{t:g}", t)
            name = f"viewer_demo_{t:g}s.png".replace(".", "_", 1)
            path = shoot(rrd, args.out / name, args.settle)
            print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
