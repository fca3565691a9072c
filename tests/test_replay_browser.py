"""The recorded Meshcat replay, opened in a real browser (headless Chromium).

A short simulation of the station with the MeshcatOverlay fed a fixed grid is
recorded, saved with ``Meshcat.StaticHtml()`` and screenshotted by Chromium
(WebGL through SwiftShader); the pixels must show the robot's orange links,
the grid's unknown-blue cells and the path's target marker (shown only by the
recorded keyframes), and not be one flat colour.
"""

import os
import shutil
import signal
import subprocess

import cv2
import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from scenex_drake.core.grid import GridSpec
from scenex_drake.sim.scenario import Scenario
from scenex_drake.sim.station import build_station
from scenex_drake.systems.meshcat_overlay import MeshcatOverlay

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_TIMEOUT = 180  # s; SwiftShader renders on the CPU


def _world_grid(scenario: Scenario) -> GridSpec:
    """The scenario's coarse grid with its origin moved from the table frame to
    world xy (the default table is not yawed)."""
    spec = scenario.grid.coarse_spec()
    cx, cy = scenario.table.center
    return GridSpec(spec.shape, spec.resolution, (spec.origin[0] + cx, spec.origin[1] + cy))


def _record(html_file, meshcat):
    scenario = Scenario()
    station = build_station(scenario, meshcat)
    spec = _world_grid(scenario)
    n = spec.size
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    overlay = builder.AddSystem(MeshcatOverlay(meshcat, spec, scenario.table.height, max_path_output=16,
                                               layers=("grid", "path", "contacts")))
    # left half of the grid known (free, with an occupied block), right half unknown
    rows, cols = spec.shape
    p = np.full(spec.shape, 0.1)
    p[rows // 3: rows // 2, cols // 6: cols // 3] = 0.95
    known = np.zeros(spec.shape)
    known[:, : cols // 2] = 1.0
    grid = builder.AddSystem(ConstantVectorSource(np.concatenate([p.ravel(), known.ravel()])))
    path = np.full(1 + 2 * 16, -1.0)
    path[0] = 6
    path[1:13] = np.column_stack([np.full(6, rows // 2), np.arange(cols // 2, cols // 2 + 6)]).ravel()
    path_src = builder.AddSystem(ConstantVectorSource(path))
    builder.Connect(grid.get_output_port(), overlay.GetInputPort("coarse_grid"))
    builder.Connect(path_src.get_output_port(), overlay.GetInputPort("path"))
    q0 = builder.AddSystem(ConstantVectorSource(np.asarray(scenario.robot.iiwa_q0)))
    builder.Connect(q0.get_output_port(), station.diagram.GetInputPort("iiwa_position"))
    head = builder.AddSystem(ConstantVectorSource(scenario.head.pan_tilt(scenario.head.fixations[0])))
    builder.Connect(head.get_output_port(), station.diagram.GetInputPort("head_position"))
    diagram = builder.Build()

    visualizer = station.diagram.GetSubsystemByName("meshcat_visualizer")
    visualizer.StartRecording(False)
    sim = Simulator(diagram)
    sim.AdvanceTo(0.5)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    overlay.frame_camera()
    html_file.write_text(meshcat.StaticHtml())


def _pids_using(root) -> list[int]:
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


def _screenshot(html, png, root):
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
        for pid in _pids_using(root):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    return proc.returncode, err.decode(errors="replace") if err else ""


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install chromium)")
def test_recorded_replay_shows_robot_and_grid(tmp_path):
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    html = tmp_path / "recording.html"
    _record(html, meshcat)
    del meshcat
    assert html.stat().st_size > 1_000_000  # the meshcat JS alone is ~2 MB
    png = tmp_path / "replay.png"
    code, err = _screenshot(html, png, tmp_path / "chromium")
    assert png.exists(), f"chromium exited {code} without a screenshot: {err[-2000:]}"
    bgr = cv2.imread(str(png), cv2.IMREAD_COLOR)
    assert bgr is not None and bgr.shape[:2] == (720, 1280)
    img = bgr[..., ::-1].astype(float) / 255.0
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    # the grid's unknown cells: UNKNOWN_RGBA (0.15, 0.35, 0.95) under the scene lights
    blue = (b > 0.5) & (b - r > 0.3) & (b - g > 0.2)
    # the iiwa's orange links (1.0, 0.42, 0.04)
    orange = (r > 0.5) & (r - b > 0.35) & (g > 0.25 * r) & (g < 0.7 * r)
    assert blue.sum() > 4000, f"{blue.sum()} unknown-blue pixels"
    assert orange.sum() > 2000, f"{orange.sum()} robot-orange pixels"
    # the path's green target marker is hidden in the static scene and shown
    # only by the recorded visibility keyframes: seeing it means the replay ran
    green = (g > 0.45) & (g - r > 0.3) & (g - b > 0.15)
    assert green.sum() > 15, f"{green.sum()} target-green pixels"
    assert img.reshape(-1, 3).std(axis=0).max() > 0.1  # not one flat colour
