"""Screenshots of the demo in the Rerun web viewer, made headless (for README and docs/).

For each sim time T, records a fresh run of scenarios/straightaway.yaml that ends at T (the
simulation is deterministic, so it is the demo up to T), serves it with the Rerun web viewer
on loopback together with a blueprint that puts the time cursor at the end and the map on
the car (the stored layout tracks the car; a fixed camera makes the pictures repeatable),
opens it in headless Chromium (software WebGL) and saves a PNG:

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
import shutil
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


def record_demo(out_dir: Path, until_s: float) -> tuple[Path, Path]:
    """The demo up to ``until_s``: its recording and a blueprint for a picture at its end."""
    import numpy as np

    from sbamp_twin.recording.rerun_layout import default_blueprint
    from sbamp_twin.runtime.sim_runner import run_scenario
    from sbamp_twin.scenario import load_scenario

    scenario = load_scenario(ROOT / "scenarios" / "straightaway.yaml")
    run_scenario(scenario.with_overrides(duration_s=until_s), out_dir)
    last = np.loadtxt(out_dir / "trajectory.csv", delimiter=",", skiprows=1, ndmin=2)[-1]
    x, y, theta = (float(v) for v in last[1:4])
    ahead = (x + 1.5 * np.cos(theta), y + 1.5 * np.sin(theta))  # as the follow view frames it
    blueprint = default_blueprint(start=ahead, track_car=False, play_state="following")
    rbl = out_dir / "screenshot.rbl"
    blueprint.save("sbamp-twin", rbl)
    return out_dir / "recording.rrd", rbl


@contextlib.contextmanager
def web_viewer(*files: Path):
    """Serve ``files`` (an .rrd and an .rbl) with the Rerun web viewer on loopback; yields
    the viewer's URL and the data source URL, and stops the viewer afterwards."""
    exe = shutil.which("rerun")
    cmd = [exe] if exe else [sys.executable, "-m", "rerun"]
    http, grpc = free_port(), free_port()
    proc = subprocess.Popen(
        [*cmd, "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(http),
         "--port", str(grpc), "--renderer", "webgl", *map(str, files)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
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
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def shoot(files: tuple[Path, Path], path: Path, settle_s: float) -> Path:
    from PIL import Image
    from playwright.sync_api import sync_playwright

    with web_viewer(*files) as (viewer, source), sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS)
        try:
            page = browser.new_page(viewport=VIEWPORT)
            page.goto(viewer + "?url=" + urllib.parse.quote(source, safe=""))
            time.sleep(settle_s)  # load the recording and draw (software renderer)
            png = page.screenshot(timeout=180_000)
        finally:
            browser.close()
    img = Image.open(io.BytesIO(png)).convert("RGB")
    # Palette PNG: a UI of flat colours stays sharp at a fraction of the bytes.
    img.quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs", help="where the PNGs go")
    ap.add_argument("--times", type=float, nargs="+", default=[8.5, 14.5],
                    help="sim times (s) to show")
    ap.add_argument("--settle", type=float, default=25.0,
                    help="seconds to let the viewer load and draw before the shot")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for t in args.times:
            files = record_demo(Path(tmp) / f"demo_{t:g}", t)
            name = f"viewer_demo_{t:g}s.png".replace(".", "_", 1)
            path = shoot(files, args.out / name, args.settle)
            print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
