"""The station Diagram: ports, holding still, the hidden object, cameras, commands."""

import gc
import re
import socket

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from scenex_drake.cli import main as scenex_main
from scenex_drake.sim import models as M
from scenex_drake.sim.scenario import load_scenario
from scenex_drake.sim.station import build_station

SCENE = """
name: station_test
stereo: {width: 320, height: 240, fx: 270.0}
objects:
  - {name: box, shape: box, size: [0.07, 0.09, 0.10], position: [0.56, 0.13], yaw: 0.3, mass: 0.4}
  - {name: can, shape: cylinder, size: [0.04, 0.12], position: [0.66, -0.13], mass: 0.3,
     color: [0.1, 0.7, 0.2, 1.0]}
  - {name: ghost, shape: ellipsoid, size: [0.05, 0.04, 0.035], position: [0.53, -0.05], mass: 0.2,
     visible: false}
head:
  fixations:
    - point: [0.60, 0.0, 0.78]
"""


@pytest.fixture(scope="module")
def held(tmp_path_factory):
    """The station after 2 s of simulated time holding the initial posture."""
    sc = load_scenario(SCENE)
    st = build_station(sc)
    ctx = st.diagram.CreateDefaultContext()
    st.fix_default_inputs(ctx)
    plant_ctx = st.plant.GetMyContextFromRoot(ctx)
    tip = st.plant.GetFrameByName(M.FINGERTIP_FRAME)
    start = {"tip": tip.CalcPoseInWorld(plant_ctx).translation().copy(),
             "objects": {n: st.object_body(n).EvalPoseInWorld(plant_ctx).translation().copy()
                         for n in st.objects}}
    sim = Simulator(st.diagram, ctx)
    sim.AdvanceTo(2.0)
    return st, ctx, start


def test_exported_ports_and_subsystems(held):
    st, ctx, _ = held
    d = st.diagram
    inputs = {d.get_input_port(i).get_name(): d.get_input_port(i).size() for i in range(d.num_input_ports())}
    assert inputs == {"iiwa_position": 7, "head_position": 2}
    outputs = {d.get_output_port(i).get_name() for i in range(d.num_output_ports())}
    assert outputs == {"iiwa_state", "head_state", "left_color_image", "right_color_image",
                       "left_depth_image", "right_depth_image", "left_label_image", "right_label_image",
                       "X_WC_left", "X_WC_right", "contact_results", "body_poses", "query_object",
                       "plant_state", "iiwa_generalized_contact_forces"}
    assert d.GetOutputPort("iiwa_state").size() == 14
    assert d.GetOutputPort("head_state").size() == 4
    for name in ("plant", "scene_graph", "iiwa_controller", "hand_controller", "camera_left", "camera_right"):
        assert d.GetSubsystemByName(name).get_name() == name
    assert d.GetSubsystemByName("plant") is st.plant


def test_holding_still_for_2s(held):
    st, ctx, start = held
    plant_ctx = st.plant.GetMyContextFromRoot(ctx)
    tip = st.plant.GetFrameByName(M.FINGERTIP_FRAME).CalcPoseInWorld(plant_ctx).translation()
    assert np.linalg.norm(tip - start["tip"]) < 1e-3
    q = st.diagram.GetOutputPort("iiwa_state").Eval(ctx)[:7]
    np.testing.assert_allclose(q, st.scenario.robot.iiwa_q0, atol=1e-3)
    # the hand holds the posture, f2_base follows f1_base through the coupler
    hq = st.plant.GetPositions(plant_ctx, st.hand)
    np.testing.assert_allclose(hq[[1, 2, 4, 5]], [-1.4] * 4, atol=0.02)
    assert hq[3] == pytest.approx(hq[0], abs=1e-4)
    # head at the fixation's pan/tilt
    np.testing.assert_allclose(st.diagram.GetOutputPort("head_state").Eval(ctx)[:2],
                               st.scenario.head.pan_tilt(st.scenario.head.fixations[0]), atol=2e-3)
    table_z = st.scenario.table.height
    for cfg in st.object_configs:
        p = st.object_body(cfg.name).EvalPoseInWorld(plant_ctx).translation()
        # resting on the table: sunk by at most a few mm into it, not through it
        assert p[2] - cfg.height() / 2 > table_z - 0.005, cfg.name
        assert p[2] - cfg.height() / 2 < table_z + 0.001, cfg.name
        assert np.linalg.norm(p[:2] - start["objects"][cfg.name][:2]) < 1e-3, cfg.name


def test_hidden_object_rendered_and_listed_for_masking(held):
    # visible: false = excluded from visual observation: rendered (it occludes), its label
    # listed so the vision chain masks its pixels (issue 11, item 5)
    st, ctx, _ = held
    ghost = st.object_body("ghost")
    assert ghost.index() in [st.plant.GetBodyByName(f"{n}_body").index() for n in st.objects]
    assert len(st.plant.GetCollisionGeometriesForBody(ghost)) == 1
    assert st.hidden_labels() == [int(ghost.index())]
    for side in ("left", "right"):
        labels = st.diagram.GetOutputPort(f"{side}_label_image").Eval(ctx).data[..., 0]
        assert int(np.sum(labels == int(ghost.index()))) > 100
        for name in ("box", "can"):
            assert int(np.sum(labels == int(st.object_body(name).index()))) > 200, (side, name)
        color = st.diagram.GetOutputPort(f"{side}_color_image").Eval(ctx).data
        assert color.shape == (240, 320, 4)
        depth = st.diagram.GetOutputPort(f"{side}_depth_image").Eval(ctx).data
        # the table under the image centre is 0.6-1.2 m from the head
        assert 0.6 < float(depth[120, 160, 0]) < 1.2


def test_camera_poses_and_stereo_geometry(held):
    st, ctx, _ = held
    XL = st.diagram.GetOutputPort("X_WC_left").Eval(ctx)
    XR = st.diagram.GetOutputPort("X_WC_right").Eval(ctx)
    assert isinstance(XL, RigidTransform)
    np.testing.assert_allclose((XL.inverse() @ XR).translation(), [0.093, 0, 0], atol=1e-6)
    np.testing.assert_allclose(XL.rotation().matrix(), XR.rotation().matrix(), atol=1e-6)
    # the fixation point projects near the image centre, midway between the cameras
    p = np.array(st.scenario.head.fixations[0].point)
    mid = 0.5 * (XL.translation() + XR.translation())
    axis = XL.rotation().col(2)
    off_axis = np.linalg.norm(np.cross(p - mid, axis)) / np.linalg.norm(p - mid)
    assert off_axis < 0.05  # rad; the 3 cm camera offset is neglected in pan_tilt


def test_arm_plant_matches_the_station(held):
    st, ctx, _ = held
    arm = st.arm_plant
    actx = arm.CreateDefaultContext()
    arm.SetPositions(actx, st.scenario.robot.iiwa_q0)
    sc = load_scenario(SCENE)
    st2 = build_station(sc)
    pctx = st2.plant.CreateDefaultContext()
    X_arm = arm.GetFrameByName(M.FINGERTIP_FRAME).CalcPoseInWorld(actx)
    X_sta = st2.plant.GetFrameByName(M.FINGERTIP_FRAME).CalcPoseInWorld(pctx)
    np.testing.assert_allclose(X_arm.GetAsMatrix4(), X_sta.GetAsMatrix4(), atol=1e-9)
    # the demo start: fingertip 10 cm over the table, pointing down, pads facing +x
    np.testing.assert_allclose(X_sta.translation(), [0.465, 0.255, 0.85], atol=1e-3)
    np.testing.assert_allclose(X_sta.rotation().col(2), [0, 0, -1], atol=2e-3)
    np.testing.assert_allclose(X_sta.rotation().col(0), [1, 0, 0], atol=2e-3)


@pytest.fixture
def meshcat_allowed(monkeypatch):
    """Meshcat (localhost only) on, remote packages still off."""
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "meshcat")


def test_view_without_meshcat_permission_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "none")
    yaml = tmp_path / "scene.yaml"
    yaml.write_text(SCENE)
    assert scenex_main(["view", str(yaml), "--no-wait"]) == 2
    assert "DRAKE_ALLOW_NETWORK" in capsys.readouterr().err


def test_diagram_and_view_commands(tmp_path, capsys, meshcat_allowed):
    yaml = tmp_path / "scene.yaml"
    yaml.write_text(SCENE + "duration: 0.1\n")
    out = tmp_path / "station.dot"
    assert scenex_main(["diagram", str(yaml), "--out", str(out)]) == 0
    dot = out.read_text()
    for name in ("iiwa_controller", "hand_controller", "camera_left", "camera_right", "iiwa_position"):
        assert name in dot
    replay = tmp_path / "replay.html"
    assert scenex_main(["view", str(yaml), "--record", str(replay), "--port", "0"]) == 0
    html = replay.read_text()
    assert len(html) > 100_000 and "<html" in html.lower()
    assert "localhost" in capsys.readouterr().out


def test_view_serves_on_localhost_and_stops(tmp_path, capsys, meshcat_allowed):
    yaml = tmp_path / "scene.yaml"
    yaml.write_text(SCENE + "duration: 0.05\n")
    assert scenex_main(["view", str(yaml), "--no-wait", "--realtime", "0"]) == 0
    out = capsys.readouterr().out
    match = re.search(r"Meshcat at http://localhost:(\d+)", out)
    assert match, out
    gc.collect()
    # the server was bound to localhost and is gone once the command returned
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", int(match.group(1))), timeout=1.0).close()
