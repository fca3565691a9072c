"""MeshcatOverlay: colour quantisation, visible boxes, path parsing, and a live
Meshcat on localhost holding the expected paths."""

import numpy as np
import pytest
from pydrake.geometry import Meshcat, MeshcatParams
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from scenex_drake.core.grid import GridSpec
from scenex_drake.errors import ScenexError
from scenex_drake.systems.meshcat_overlay import (
    MeshcatOverlay,
    bar_steps,
    grey_rgba,
    grid_visibility,
    path_cells,
    quantize,
    segment_pose,
)
from scenex_drake.systems.messages import GridBelief, HapticMeasurement, PlannedPath


def test_quantize_bins_clip_and_nan():
    v = [0.0, 0.24, 0.25, 0.5, 0.99, 1.0, 1.5, -0.2, np.nan]
    assert quantize(v, 4).tolist() == [0, 0, 1, 2, 3, 3, 3, 0, 0]
    assert quantize([0.1, 0.3, 0.5], 2, 0.0, 0.4).tolist() == [0, 1, 1]
    with pytest.raises(ScenexError):
        quantize([0.5], 0)
    with pytest.raises(ScenexError):
        quantize([0.5], 4, 1.0, 1.0)


def test_grey_levels_run_light_to_dark():
    g = [grey_rgba(k, 4)[0] for k in range(4)]
    assert g == pytest.approx([0.84125, 0.62375, 0.40625, 0.18875])
    assert grey_rgba(2, 4)[:3] == (g[2], g[2], g[2])


def test_grid_visibility_one_grey_box_per_known_cell_none_for_unknown():
    vis = grid_visibility([0.1, 0.6, 0.9, 0.5, 0.5], [1, 1, 1, 0, 1], 4)
    assert vis.tolist() == [[True, False, False, False],
                            [False, False, True, False],
                            [False, False, False, True],
                            [False, False, False, False],
                            [False, False, True, False]]


def test_bar_steps_never_zero():
    assert bar_steps([0.0, 0.5, 1.0, 2.0], 1.0, 20).tolist() == [1, 11, 20, 20]


def test_path_cells_stops_at_bad_cells():
    shape = (3, 4)
    assert path_cells([[0, 1], [1, 1], [2, 3]], shape).tolist() == [1, 5, 11]
    assert path_cells([[0, 1], [5, 0], [2, 3]], shape).tolist() == [1]  # row 5 is off the grid
    assert path_cells(np.zeros((0, 2)), shape).size == 0


def test_segment_pose_midpoint_length_axis():
    X, length = segment_pose([0.0, 0.0, 0.5], [0.03, 0.04, 0.5])
    assert length == pytest.approx(0.05)
    assert X.translation() == pytest.approx([0.015, 0.02, 0.5])
    assert X.rotation().matrix()[:, 0] == pytest.approx([0.6, 0.8, 0.0])


@pytest.fixture
def meshcat():
    m = Meshcat(MeshcatParams(host="localhost", port=0))
    yield m
    del m  # the server thread stops with the object


def _overlay_sim(meshcat, spec):
    overlay = MeshcatOverlay(meshcat, spec, z_table=0.7, max_contacts=4,
                             publish_period=0.1, prefix="ov")
    builder = DiagramBuilder()
    builder.AddSystem(overlay)
    sim = Simulator(builder.Build())
    ctx = overlay.GetMyContextFromRoot(sim.get_mutable_context())
    return overlay, sim, ctx


def test_overlay_creates_every_layer_up_front(meshcat):
    assert meshcat.web_url().startswith("http://localhost:")
    spec = GridSpec((3, 4), 0.05, (0.2, -0.1))
    overlay, sim, ctx = _overlay_sim(meshcat, spec)
    assert overlay.get_name() == "meshcat_overlay"
    names = [overlay.get_input_port(i).get_name() for i in range(overlay.num_input_ports())]
    assert names == ["coarse_grid", "gp_prediction", "path", "measurement"]
    for layer in ("grid", "gp_mean", "gp_variance", "path", "contacts"):
        assert meshcat.HasPath(overlay.layer_path(layer))
    for cell in range(12):
        for level in range(4):
            assert meshcat.HasPath(overlay.grid_box_path(cell, level))
        assert meshcat.HasPath(f"/ov/path/cell/{cell}")
        assert meshcat.HasPath(f"/ov/gp_variance/{cell}/bar")
    assert meshcat.HasPath("/ov/grid/unknown")
    assert meshcat.HasPath("/ov/contacts/3") and not meshcat.HasPath("/ov/contacts/4")
    assert not meshcat.HasPath(overlay.grid_box_path(12, 0))


def test_overlay_records_contacts_and_sends_only_changes(meshcat):
    spec = GridSpec((3, 4), 0.05, (0.2, -0.1))
    overlay, sim, ctx = _overlay_sim(meshcat, spec)
    p = np.full(12, 0.5)
    known = np.zeros(12)
    overlay.GetInputPort("coarse_grid").FixValue(ctx, GridBelief(p.reshape(3, 4), known.reshape(3, 4) > 0.5, 0))
    overlay.GetInputPort("path").FixValue(ctx, PlannedPath(np.array([[0, 0], [0, 1]])))
    overlay.GetInputPort("measurement").FixValue(ctx, HapticMeasurement(1, (2, 3), True, np.log(0.9), np.log(0.1)))
    meshcat.StartRecording(frames_per_second=10, set_visualizations_while_recording=False)
    sim.AdvanceTo(0.35)
    # contact in cell (2, 3): centre x = 0.2 + 3.5 * 0.05, y = -0.1 + 2.5 * 0.05
    assert overlay.contact_points(ctx) == pytest.approx(np.array([[0.375, 0.025, 0.73]]))
    # a measurement without contact adds no marker; the same seq is not counted twice
    overlay.GetInputPort("measurement").FixValue(ctx, HapticMeasurement(2, (0, 0), False, np.log(0.2), np.log(0.8)))
    sim.AdvanceTo(0.55)
    assert overlay.contact_points(ctx).shape == (1, 3)

    meshcat.PublishRecording()
    size_a = len(meshcat.StaticHtml())
    sim.AdvanceTo(1.05)  # five more publishes of unchanged inputs add no keyframes
    meshcat.PublishRecording()
    size_b = len(meshcat.StaticHtml())
    known[5] = 1.0
    p[5] = 0.95
    overlay.GetInputPort("coarse_grid").FixValue(ctx, GridBelief(p.reshape(3, 4), known.reshape(3, 4) > 0.5, 1))
    sim.AdvanceTo(1.25)  # one cell changes: one box shown
    meshcat.PublishRecording()
    size_c = len(meshcat.StaticHtml())
    assert size_b == size_a
    assert 0 < size_c - size_b < 400
    meshcat.StopRecording()
