"""The recorded Meshcat replay, opened in a real browser (headless Chromium).

A short simulation of the station with the MeshcatOverlay fed a fixed grid is
recorded, saved with ``Meshcat.StaticHtml()`` and screenshotted by Chromium
(WebGL through SwiftShader); the pixels must show the robot's orange links,
the grid's unknown-blue cells and the path's target marker (shown only by the
recorded keyframes), and not be one flat colour.
"""

import numpy as np
import pytest
from browser import CHROMIUM, colour_masks, screenshot
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource, ConstantVectorSource

from scenex_drake.core.grid import GridSpec
from scenex_drake.sim.scenario import Scenario
from scenex_drake.sim.station import build_station
from scenex_drake.systems.meshcat_overlay import MeshcatOverlay
from scenex_drake.systems.messages import GridBelief, PlannedPath, abstract_port_model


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
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    overlay = builder.AddSystem(MeshcatOverlay(meshcat, spec, scenario.table.height,
                                               layers=("grid", "path", "contacts")))
    # left half of the grid known (free, with an occupied block), right half unknown
    rows, cols = spec.shape
    p = np.full(spec.shape, 0.1)
    p[rows // 3: rows // 2, cols // 6: cols // 3] = 0.95
    known = np.zeros(spec.shape)
    known[:, : cols // 2] = 1.0
    grid = builder.AddSystem(ConstantValueSource(abstract_port_model(GridBelief(p, known > 0.5, 0))))
    cells = np.column_stack([np.full(6, rows // 2), np.arange(cols // 2, cols // 2 + 6)])
    path_src = builder.AddSystem(ConstantValueSource(abstract_port_model(PlannedPath(cells))))
    builder.Connect(grid.get_output_port(), overlay.GetInputPort("coarse_grid"))
    builder.Connect(path_src.get_output_port(), overlay.GetInputPort("path"))
    q0 = builder.AddSystem(ConstantVectorSource(np.asarray(scenario.robot.iiwa_q0)))
    builder.Connect(q0.get_output_port(), station.diagram.GetInputPort("iiwa_position"))
    head = builder.AddSystem(ConstantVectorSource(scenario.home_pan_tilt()))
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


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install chromium)")
def test_recorded_replay_shows_robot_and_grid(tmp_path):
    meshcat = Meshcat(MeshcatParams(host="localhost", port=0))
    html = tmp_path / "recording.html"
    _record(html, meshcat)
    del meshcat
    assert html.stat().st_size > 1_000_000  # the meshcat JS alone is ~2 MB
    png = tmp_path / "replay.png"
    code, err = screenshot(html, png, tmp_path / "chromium")
    assert png.exists(), f"chromium exited {code} without a screenshot: {err[-2000:]}"
    m = colour_masks(png)
    assert m["shape"] == (720, 1280)
    assert m["blue"].sum() > 4000, f"{m['blue'].sum()} unknown-blue pixels"
    assert m["orange"].sum() > 2000, f"{m['orange'].sum()} robot-orange pixels"
    # the path's green target marker is hidden in the static scene and shown
    # only by the recorded visibility keyframes: seeing it means the replay ran
    assert m["green"].sum() > 15, f"{m['green'].sum()} target-green pixels"
    assert m["spread"] > 0.1  # not one flat colour
