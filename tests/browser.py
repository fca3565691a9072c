"""Headless Chromium for the replay tests: screenshots of a Meshcat StaticHtml
file and the colour classes the tests look for in them."""

import os
import shutil
import signal
import subprocess

import cv2
import numpy as np

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_TIMEOUT = 180  # s; SwiftShader renders on the CPU


def pids_using(root) -> list[int]:
    """Processes whose command line names our (unique, per-test) browser
    directory: the browser and its helpers (which start their own sessions,
    so killing the process group is not enough)."""
    key = str(root).encode()
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as f:
                    if key in f.read():
                        pids.append(int(entry))
            except OSError:
                pass
    return pids


def screenshot(html, png, root):
    """Screenshot of ``html`` by headless Chromium; everything it writes (profile,
    crash database, caches) stays under ``root``; every process it starts is
    killed before returning."""
    root.mkdir()
    env = dict(os.environ, HOME=str(root), XDG_CONFIG_HOME=str(root / "config"),
               XDG_CACHE_HOME=str(root / "cache"))
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu-sandbox",
           "--enable-unsafe-swiftshader", "--use-gl=angle", "--use-angle=swiftshader",
           "--disable-background-networking", "--disable-component-update", "--no-first-run",
           "--disable-extensions", "--disable-sync", "--no-default-browser-check",
           "--disable-crash-reporter", "--disable-breakpad",
           f"--user-data-dir={root / 'profile'}", "--window-size=1280,720", "--hide-scrollbars",
           "--virtual-time-budget=4000", f"--screenshot={png}", html.as_uri()]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True, env=env)
    try:
        _, err = proc.communicate(timeout=CHROMIUM_TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid in pids_using(root):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    return proc.returncode, err.decode(errors="replace") if err else ""


def colour_masks(png) -> dict:
    """Pixel masks of a screenshot: the grid's unknown blue (UNKNOWN_RGBA under
    the scene lights), the iiwa's orange links, the path's green target marker, the hand's
    yellow pads and black fingers;
    and ``spread``, the largest per-channel standard deviation (0 = one flat colour)."""
    bgr = cv2.imread(str(png), cv2.IMREAD_COLOR)
    assert bgr is not None, f"{png} is not an image"
    img = bgr[..., ::-1].astype(float) / 255.0
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return {
        "shape": bgr.shape[:2],
        "blue": (b > 0.5) & (b - r > 0.3) & (b - g > 0.2),
        "orange": (r > 0.5) & (r - b > 0.35) & (g > 0.25 * r) & (g < 0.7 * r),
        "green": (g > 0.45) & (g - r > 0.3) & (g - b > 0.15),
        # the hand: yellow tactile pads on black fingers
        "yellow": (r > 0.6) & (g > 0.5) & (b < 0.35) & (np.abs(r - g) < 0.25),
        "black": (r < 0.2) & (g < 0.2) & (b < 0.2),
        "spread": float(img.reshape(-1, 3).std(axis=0).max()),
    }
