"""Screenshots of a Meshcat replay (``recording.html``) with headless Chromium.

WebGL runs on the CPU through SwiftShader. Everything Chromium writes (profile,
crash database, caches) stays under a folder the caller gives, and every
process it starts is killed before :func:`screenshot` returns.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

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


def screenshot(html, png, root, size=(1280, 720), budget_ms: int = 4000):
    """Screenshot of ``html`` by headless Chromium; everything it writes (profile,
    crash database, caches) stays under ``root``; every process it starts is
    killed before returning."""
    if CHROMIUM is None:
        raise RuntimeError("chromium not found (Debian: apt-get install chromium)")
    html, png, root = Path(html).resolve(), Path(png).resolve(), Path(root)
    root.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, HOME=str(root), XDG_CONFIG_HOME=str(root / "config"),
               XDG_CACHE_HOME=str(root / "cache"))
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu-sandbox",
           "--enable-unsafe-swiftshader", "--use-gl=angle", "--use-angle=swiftshader",
           "--disable-background-networking", "--disable-component-update", "--no-first-run",
           "--disable-extensions", "--disable-sync", "--no-default-browser-check",
           "--disable-crash-reporter", "--disable-breakpad",
           f"--user-data-dir={root / 'profile'}", f"--window-size={size[0]},{size[1]}", "--hide-scrollbars",
           f"--virtual-time-budget={budget_ms}", f"--screenshot={png}", html.as_uri()]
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
