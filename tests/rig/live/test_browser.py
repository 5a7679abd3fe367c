"""The dashboard in a real browser: Rerun's bundled web viewer in headless Chromium.

The feeder (``feeder_command``) is ``rig run protocols/demo.yaml --rerun serve`` on the
virtual robot, paced to real time, serving the dashboard over gRPC. The test waits until
both legs' colours show in the walker and in the series, and the CAN light is lit: green,
since the virtual robot's link is clean. The screenshot goes
to the test's tmp_path (dashboard.png); with the environment variable ``UPDATE_DOCS=1`` it
is also copied to docs/dashboard.png, the picture the docs show (otherwise the tracked
file is left alone, so ``make test`` leaves the worktree clean)::

    UPDATE_DOCS=1 .venv/bin/pytest -q tests/rig/live/test_browser.py
"""

from __future__ import annotations

import io
import os
import shutil
import socket
import subprocess
import sys
import time
import urllib.parse
from pathlib import Path

import numpy as np
import pytest

from rig.live.drawing import LEG_COLOURS
from rig.live.viewer import start_web_viewer, stop_web_viewer

ROOT = Path(__file__).resolve().parents[3]
DOCS_SCREENSHOT = ROOT / "docs" / "dashboard.png"
VIEWPORT = {"width": 1280, "height": 800}
#: How long the leg colours may take to show. Chromium renders the viewer in software
#: (SwiftShader): on 2 busy cores one screenshot takes up to ~30 s.
TIMEOUT_S = 180.0
SCREENSHOT_TIMEOUT_MS = 60_000
#: ``rig run`` imports the model and Rerun before it serves: on 2 busy cores, over 30 s.
FEEDER_START_S = 120.0
CHROMIUM = shutil.which("chromium")

try:
    from playwright.sync_api import sync_playwright
except ImportError:  # pragma: no cover
    sync_playwright = None

pytestmark = [
    pytest.mark.skipif(CHROMIUM is None, reason="needs chromium on PATH (apt install chromium)"),
    pytest.mark.skipif(sync_playwright is None, reason="needs playwright (pip install playwright)"),
]

# Regions of the 1280 x 800 page (the blueprint's rows: walker, series, status/tally/CAN).
WALKER_ROWS = (0.06, 0.27)
SERIES_ROWS = (0.30, 0.54)
#: The CAN light: the third of four columns, the top of the bottom row.
LIGHT_ROWS, LIGHT_COLUMNS = (0.60, 0.70), (0.46, 0.66)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def feeder_command(grpc_port: int, out: Path) -> list[str]:
    """What serves the dashboard on 127.0.0.1:grpc_port: a real session, in real time."""
    return [
        sys.executable, "-m", "rig.cli", "run", str(ROOT / "protocols" / "demo.yaml"),
        "--out", str(out), "--pace", "1", "--rerun", f"serve=127.0.0.1:{grpc_port}",
    ]  # fmt: skip


def wait_listening(port: int, proc: subprocess.Popen, timeout_s: float = 30.0) -> None:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if proc.poll() is not None:
            raise RuntimeError(f"{proc.args} exited with {proc.returncode}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise TimeoutError(f"nothing listens on port {port} after {timeout_s} s")


def colour_count(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 14) -> int:
    return int((np.abs(img[..., :3].astype(int) - np.array(rgb)).max(axis=-1) <= tol).sum())


def band(img: np.ndarray, rows: tuple[float, float]) -> np.ndarray:
    h = img.shape[0]
    return img[int(rows[0] * h) : int(rows[1] * h)]


def all_drawn(img: np.ndarray, min_px: int = 15) -> dict[str, int]:
    out = {}
    for name, rows in (("walker", WALKER_ROWS), ("series", SERIES_ROWS)):
        for leg, rgb in LEG_COLOURS.items():
            out[f"{name}/leg{leg}"] = colour_count(band(img, rows), rgb)
    return out


def light(img: np.ndarray) -> dict[str, int]:
    """Pixels of the CAN light's colours in its region: lit once a health window closed."""
    from rig.live.painter import FAULT_COLOUR, OK_COLOUR

    w = img.shape[1]
    region = band(img, LIGHT_ROWS)[:, int(LIGHT_COLUMNS[0] * w) : int(LIGHT_COLUMNS[1] * w)]
    return {"ok": colour_count(region, OK_COLOUR), "fault": colour_count(region, FAULT_COLOUR)}


def ready(counts: dict[str, int], lit: dict[str, int]) -> bool:
    return min(counts.values()) >= 15 and max(lit.values()) >= 2000


def stop(proc: subprocess.Popen | None) -> None:
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


def save_small_png(png: bytes, path: Path) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    img = Image.open(io.BytesIO(png)).convert("RGB")
    img.save(path, optimize=True)
    if path.stat().st_size > 300_000:
        img.quantize(colors=128).save(path, optimize=True)


def test_dashboard_in_headless_chromium(tmp_path):
    from PIL import Image

    screenshot = tmp_path / "dashboard.png"
    grpc_port, web_port = free_port(), free_port()
    grpc_url = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    feeder = viewer = None
    try:
        feeder = subprocess.Popen(
            feeder_command(grpc_port, tmp_path / "logs"),
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        wait_listening(grpc_port, feeder, FEEDER_START_S)
        viewer, _ = start_web_viewer(("127.0.0.1", grpc_port), web_port)
        wait_listening(web_port, viewer)
        page_url = f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(grpc_url, safe='')}"
        with sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=CHROMIUM,
                args=[
                    "--no-sandbox",
                    "--enable-unsafe-swiftshader",
                    "--use-angle=swiftshader",
                    "--disable-background-networking",
                    "--disable-component-update",
                    "--disable-sync",
                    "--no-first-run",
                ],
            )
            try:
                page = browser.new_page(viewport=VIEWPORT)
                page.goto(page_url, wait_until="load", timeout=30_000)
                t_end = time.monotonic() + TIMEOUT_S
                counts: dict[str, int] = {}
                lit: dict[str, int] = {}
                while time.monotonic() < t_end:
                    png = page.screenshot(timeout=SCREENSHOT_TIMEOUT_MS)
                    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
                    counts, lit = all_drawn(img), light(img)
                    if ready(counts, lit):
                        time.sleep(1.0)  # one more second of walking for the picture
                        png = page.screenshot(timeout=SCREENSHOT_TIMEOUT_MS)
                        img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
                        counts, lit = all_drawn(img), light(img)
                        break
                    time.sleep(1.5)
                save_small_png(png, screenshot)
                if os.environ.get("UPDATE_DOCS") == "1":
                    shutil.copyfile(screenshot, DOCS_SCREENSHOT)
            finally:
                browser.close()
        assert feeder.poll() is None, feeder.stderr.read().decode() if feeder.stderr else ""
        assert min(counts.values()) >= 15, (
            f"leg colours not drawn in both regions after {TIMEOUT_S} s: {counts}; see {screenshot}"
        )
        # the virtual robot's link is clean: the light is green, never red
        assert lit["ok"] >= 2000 and lit["fault"] == 0, f"CAN light: {lit}; see {screenshot}"
    finally:
        stop(feeder)
        if viewer is not None:
            stop_web_viewer(viewer)
