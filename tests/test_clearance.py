"""The links' clearance from what the head saw: sphere covers, height-map columns, the waypoint
test, and the fingertip IK refusing a move whose hand would sweep through a tall box."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Sphere
from pydrake.math import RigidTransform, RollPitchYaw

from scenex_drake.errors import ScenexError
from scenex_drake.planning.clearance import Clearance, LinkSpheres, column_points, sphere_cover, with_stop

SCENE = Path(__file__).parent / "data" / "small_closed_loop.yaml"


def _covered(points, centers, radii):
    d = np.linalg.norm(points[:, None, :] - centers[None], axis=-1)
    return np.any(d <= radii[None] + 1e-9, axis=1)


def _in_cylinder(r, length):
    """Points of a z-axis cylinder from uniform u in [0, 1]^3 (u = 0 or 1: the rim and the end faces)."""
    return lambda u: np.c_[r * np.sqrt(u[:, 0]) * np.cos(6.283 * u[:, 1]),
                           r * np.sqrt(u[:, 0]) * np.sin(6.283 * u[:, 1]), length * (u[:, 2] - 0.5)]


@pytest.mark.parametrize("shape, sample", [
    (Cylinder(0.05, 0.30), _in_cylinder(0.05, 0.30)),
    (Cylinder(0.04, 0.045), _in_cylinder(0.04, 0.045)),
    (Box(0.022, 0.03, 0.0865), lambda u: (u - 0.5) * [0.022, 0.03, 0.0865]),
    (Capsule(0.02, 0.1), _in_cylinder(0.02, 0.1)),
    (Sphere(0.07), lambda u: 0.07 * u[:, :1] ** (1 / 3) * (u - 0.5) / np.linalg.norm(u - 0.5, axis=1, keepdims=True)),
])
def test_sphere_cover_holds_every_point_of_the_shape(shape, sample):
    X_BG = RigidTransform(RollPitchYaw(0.3, -0.2, 1.0), [0.1, -0.05, 0.2]).GetAsMatrix4()
    c, r = sphere_cover(shape, X_BG)
    u = np.random.default_rng(0).random((4000, 3))
    u[:1000] = np.round(u[:1000])                  # the corners and the rims as well
    u[1000:2000, 0] = 1.0
    p_G = sample(u)
    p_B = p_G @ X_BG[:3, :3].T + X_BG[:3, 3]
    assert _covered(p_B, c, r).all()
    # and not much more: no sphere reaches farther than 1.12x the cross-section's circumradius
    assert len(r) <= 8


def test_sphere_cover_names_an_unsupported_shape():
    with pytest.raises(ScenexError, match="Convex"):
        sphere_cover(Convex(str(Path(__file__).parent / "data" / "no_such_mesh.obj")), np.eye(4))


def test_column_points_fill_each_cell_up_to_its_height_in_world():
    h = np.zeros((3, 4))
    h[1, 2] = 0.05
    h[0, 0] = 0.005                                   # under min_height: no column
    X_WT = RigidTransform([0.55, 0.0, 0.75]).GetAsMatrix4()
    p = column_points(h, (-0.1, -0.2), 0.01, X_WT)
    assert p.shape == (5, 3)
    assert np.allclose(p[:, :2], [0.55 - 0.1 + 0.025, -0.2 + 0.015])
    assert np.allclose(p[:, 2], 0.75 + np.array([0.005, 0.015, 0.025, 0.035, 0.045]))
    assert column_points(np.zeros((2, 2)), (0, 0), 0.01, X_WT).shape == (0, 3)
    with pytest.raises(ScenexError, match="2-D"):
        column_points(np.zeros(4), (0, 0), 0.01, X_WT)


def test_first_hit_is_the_waypoint_that_comes_within_the_margin():
    spheres = LinkSpheres(("a", "b"), (np.zeros((1, 3)), np.zeros((1, 3))), (np.array([0.05]), np.array([0.02])))
    c = Clearance(spheres, margin=0.01)
    c.set_points(np.array([[1.0, 0.0, 0.0]]))
    # sphere a moves toward the point along x: its gap 1 - x - 0.05 falls below 0.01 at x > 0.94
    xs = np.linspace(0.0, 0.96, 25)
    way = [np.array([[x, 0.0, 0.0], [0.0, 5.0, 0.0]]) for x in xs]
    w, body, gap = c.first_hit(way)
    assert body == 0 and xs[w] > 0.94 and xs[w - 1] <= 0.94 and np.isclose(gap, 1.0 - xs[w] - 0.05)
    assert c.first_hit(way[:w]) is None
    # already that close at the start and moving away: allowed (an arm stopped beside a box leaves)
    assert c.first_hit(way[::-1]) is None
    # ... and so is the lattice's ripple on the way (up to 1.5 mm closer than at the start), not more
    near = way[-1]
    ripple = [near, near - [[0.0012, 0, 0], [0, 0, 0]], near + [[0.0014, 0, 0], [0, 0, 0]]]
    assert c.first_hit(ripple) is None
    assert c.first_hit(ripple + [near + [[0.0016, 0, 0], [0, 0, 0]]])[0] == 3
    strict = Clearance(spheres, margin=0.01, leeway=0.0)
    strict.set_points(np.array([[1.0, 0.0, 0.0]]))
    assert strict.first_hit(ripple)[0] == 2
    # lifted straight up from there (the first waypoints, ``rising``), a sphere inside may come closer
    assert c.first_hit(ripple + [near + [[0.0016, 0, 0], [0, 0, 0]]], rising=4) is None
    assert c.first_hit(ripple + [near + [[0.0016, 0, 0], [0, 0, 0]]], rising=3)[0] == 3
    # ... but one that starts outside the margin may not come within it
    assert c.first_hit([way[0], way[23], way[24]], rising=3)[0] == 2
    # the slack counts against the gap
    wide = Clearance(spheres, margin=0.01, slack=0.1)
    wide.set_points(np.array([[1.0, 0.0, 0.0]]))
    assert c.first_hit([way[0], way[23]]) is None and wide.first_hit([way[0], way[23]])[0] == 1
    c.set_points(np.array([[1.0, 0.0, 0.0]]), key="same")
    c.set_points(np.zeros((0, 3)), key="same")       # same key: kept, not rebuilt
    assert c.first_hit(way) is not None
    # no points: nothing to hit
    c.set_points(np.zeros((0, 3)))
    assert c.first_hit(way) is None
    with pytest.raises(ScenexError, match="margin"):
        Clearance(spheres, margin=-0.01)
    with pytest.raises(ScenexError, match="leeway"):
        Clearance(spheres, leeway=0.05)


@pytest.fixture(scope="module")
def arm_ik():
    from scenex_drake.planning.clearance import link_spheres
    from scenex_drake.sim import models as M
    from scenex_drake.sim.params import fingertip_ik
    from scenex_drake.sim.scenario import load_scenario
    from scenex_drake.sim.station import build_station

    sc = load_scenario(SCENE)
    st = build_station(sc)
    ik = fingertip_ik(st.arm_plant, sc)
    spheres = link_spheres(st.plant, st.scene_graph.model_inspector(), [st.iiwa, st.hand], exclude=M.SENSING_BODIES)
    ik.set_clearance(Clearance(spheres, 0.01, slack=0.007))
    return sc, ik, spheres


def test_the_sensing_fingertip_is_left_out_and_every_other_link_is_in(arm_ik):
    _, _, spheres = arm_ik
    assert "f3_distal" not in spheres.bodies and "f3_distal_pad" not in spheres.bodies
    for name in ("iiwa_link_7", "sdh_palm", "f3_proximal", "f1_distal", "f2_distal"):
        assert name in spheres.bodies


def test_a_move_whose_hand_would_sweep_through_a_tall_box_is_refused(arm_ik):
    """A 25 cm column 5 cm ahead of the target: the fingertip would stop short of it, but the
    hand's other fingers reach past the tip and would go through it. Without the column the same
    move is planned; a 2 cm column there (under the hand) does not stop it."""
    sc, ik, _ = arm_ik
    q0 = np.asarray(sc.robot.iiwa_q0, float)
    z = sc.table.height + sc.exploration.fingertip_height
    p0 = ik.fingertip_pose(q0).translation()
    target = np.array([p0[0] + 0.06, p0[1], z])

    def column(height):
        xy = target[:2] + [0.05, 0.0]
        zs = np.arange(0.005, height, 0.01)
        return np.c_[np.full((len(zs), 2), xy), sc.table.height + zs]

    ik.clearance.set_points(np.zeros((0, 3)))
    ok, phases, why = ik.plan_move(q0, target, 0.0)
    assert ok, why
    ik.clearance.set_points(column(0.25))
    ok, _, why = ik.plan_move(q0, target, 0.0)
    assert not ok and why.startswith("collision: ") and "of a seen object" in why, why
    ik.clearance.set_points(column(0.02))
    ok, _, why = ik.plan_move(q0, target, 0.0)
    assert ok, why


def test_the_closed_loop_wires_the_height_map_only_with_a_clearance():
    from scenex_drake.sim.closed_loop import build_closed_loop
    from scenex_drake.sim.scenario import load_scenario

    def source_of_heights(overrides):
        loop = build_closed_loop(load_scenario(SCENE, overrides=overrides), None, strategy="stc", budget=1)
        ctrl = loop.controller
        for (dst, dst_port), (src, src_port) in loop.diagram.connection_map().items():
            if dst is ctrl and dst.get_input_port(dst_port).get_name() == "object_heights":
                return src.get_name(), src.get_output_port(src_port).get_name(), ctrl.ik.clearance.margin
        return None, ctrl.ik.clearance

    assert source_of_heights([]) == (None, None)
    assert source_of_heights(["exploration.link_clearance=0.015"]) == ("grid_projection", "object_heights", 0.015)
    with pytest.raises(ScenexError, match="exploration.link_clearance"):
        load_scenario(SCENE, overrides=["exploration.link_clearance=-0.01"])


def test_a_target_where_the_tip_already_is_needs_no_turn(arm_ik):
    """Staying in a cell asks for no move, whatever the yaw: the turn in place it used to plan
    could be the one move that swept the hand through a box beside it."""
    sc, ik, _ = arm_ik
    q0 = np.asarray(sc.robot.iiwa_q0, float)
    p0 = ik.fingertip_pose(q0).translation()
    ik.clearance.set_points(np.zeros((0, 3)))
    yaw_now = ik.pad_yaw(q0)
    assert ik.plan_move(q0, p0 + [0.001, 0.0, 0.0], yaw_now + 1.5) == (True, [], "")
    ok, phases, _ = ik.plan_move(q0, p0 + [0.004, 0.0, 0.0], yaw_now + 1.5)
    assert ok and len(phases) >= 2          # 4 mm away: a real move, with its turn
    # a move from above is always made (it puts the finger down into its cell)
    ok, phases, _ = ik.plan_move(q0, p0, yaw_now, approach_z=p0[2] + 0.1)
    assert ok and len(phases) >= 1


# -- felt obstacles: where the reflex stopped the finger above the sweep height
FELT = np.array([[0.50, 0.10, 0.88]])   # something 11 cm over the table (top 0.75 + 0.13)


def _line(a, b, n=11):
    return np.linspace(np.asarray(a, float), np.asarray(b, float), n)


def test_a_felt_point_refuses_the_descents_and_low_crossings_near_it_and_nothing_else():
    from scenex_drake.planning.clearance import FeltObstacles

    felt = FeltObstacles(FELT, radius=0.035, above=0.03, floor=0.78)
    # straight down 2 cm beside it: the first waypoint down is refused
    assert felt.first_hit(_line([0.52, 0.10, 0.90], [0.52, 0.10, 0.77])) == 1
    # rising away from the stop is free, and so is a descent 4 cm away (beyond the radius)
    assert felt.first_hit(_line([0.52, 0.10, 0.89], [0.52, 0.10, 0.95])) is None
    assert felt.first_hit(_line([0.50, 0.06, 0.95], [0.50, 0.06, 0.77])) is None
    assert felt.first_hit(_line([0.50, 0.0645, 0.95], [0.50, 0.0645, 0.77])) is None   # 35.5 mm: just beyond
    assert felt.first_hit(_line([0.50, 0.0665, 0.95], [0.50, 0.0665, 0.77])) is not None  # 33.5 mm: within
    # crossing over it: at 0.905 (below its height + 3 cm) refused, at 0.915 free
    assert felt.first_hit(_line([0.40, 0.10, 0.905], [0.60, 0.10, 0.905], 21)) == 7   # x 0.47: 30 mm off
    assert felt.first_hit(_line([0.40, 0.10, 0.915], [0.60, 0.10, 0.915], 21)) is None
    # the haptic sweep at the sweep height (at or below the floor) is to meet objects: free, even
    # from a start the IK put 0.3 mm high
    assert felt.first_hit(_line([0.40, 0.10, 0.77], [0.60, 0.10, 0.77], 21)) is None
    assert felt.first_hit(np.vstack([[0.48, 0.10, 0.7703], _line([0.48, 0.10, 0.77], [0.60, 0.10, 0.77])])) is None
    # at the stop: standing still, and level straight away from it, are free; level toward it is not
    assert felt.first_hit(_line([0.51, 0.10, 0.88], [0.51, 0.10, 0.88], 2)) is None
    assert felt.first_hit(_line([0.51, 0.10, 0.88], [0.56, 0.10, 0.88], 6)) is None
    assert felt.first_hit(_line([0.53, 0.10, 0.88], [0.51, 0.10, 0.88], 3)) == 1
    assert FeltObstacles().first_hit(_line([0.52, 0.10, 0.90], [0.52, 0.10, 0.77])) is None


def test_a_stop_above_the_sweep_height_is_felt_at_the_tip_and_the_torques_point_once():
    nan3 = (np.nan,) * 3
    # a stop at the sweep height is no felt obstacle
    assert with_stop((), (0.5, 0.2, 0.785), (0.52, 0.2, 0.785), sweep_z=0.77) == ()
    felt = with_stop((), (0.5, 0.2, 0.83), nan3, sweep_z=0.77)
    assert felt == ((0.5, 0.2, 0.83),)
    # the hold placed it later: the torques' point is added, the tip's is not added again
    felt = with_stop(felt, (0.5, 0.2, 0.83), (0.52, 0.2, 0.83), sweep_z=0.77)
    assert felt == ((0.5, 0.2, 0.83), (0.52, 0.2, 0.83))
    assert with_stop(felt, (0.5, 0.2, 0.83), (0.52, 0.2, 0.83), sweep_z=0.77) == felt
    many = ()
    for k in range(20):
        many = with_stop(many, (0.4 + 0.01 * k, 0.0, 0.83), nan3, sweep_z=0.77, kept=16)
    assert len(many) == 16 and many[-1][0] == pytest.approx(0.59)


def test_the_ik_comes_down_beside_a_felt_point_only_from_above_and_away_from_it(arm_ik):
    """The finger was stopped 10 cm over the table on something at (x0 + 1 cm, y0). A target
    right below the tip is refused (every plan ends coming down on it); one 5 cm off is planned
    from above, never lower than the felt height near it. Without the felt point both are
    planned."""
    from scenex_drake.planning.clearance import FeltObstacles

    sc, ik, _ = arm_ik
    ik.clearance.set_points(np.zeros((0, 3)))
    q0 = np.asarray(sc.robot.iiwa_q0, float)
    z = sc.table.height + sc.exploration.fingertip_height
    p0 = ik.fingertip_pose(q0).translation()
    high = np.array([p0[0], p0[1], z + 0.10])
    res = ik.solve(high, ik.pad_yaw(q0), q0)
    assert res.ok, res.reason
    felt = FeltObstacles(np.array([[high[0] + 0.01, high[1], high[2]]]), floor=z + 0.01)
    approach = sc.table.height + 0.20
    below, aside = np.array([high[0], high[1], z]), np.array([high[0], high[1] - 0.05, z])
    try:
        for target in (below, aside):
            ok, _, why = ik.plan_move(res.q, target, 0.0, approach_z=approach)
            assert ok, why
        ik.set_felt(felt)
        ok, _, why = ik.plan_move(res.q, below, 0.0, approach_z=approach)
        assert not ok and why.startswith("felt: "), why
        ok, phases, why = ik.plan_move(res.q, aside, 0.0, approach_z=approach)
        assert ok, why
        tips = np.vstack([p[1] for p in phases])
        near = np.hypot(tips[:, 0] - felt.points[0, 0], tips[:, 1] - felt.points[0, 1]) < felt.radius
        assert tips[near, 2].min() >= high[2] - 1e-3      # near it, only up from where it stopped
        assert np.max(tips[:, 2]) >= approach - 1e-3       # across from above
    finally:
        ik.set_felt(None)


def test_where_the_arm_cannot_rise_a_move_from_above_first_slides_toward_its_base(arm_ik, monkeypatch):
    """tabletop_hard: at the grid's far corner the arm cannot lift the finger over a 25 cm box
    (1.03 m), so every hop from there failed; it now comes 3-9 cm in first, level, and rises there."""
    import scenex_drake.planning.fingertip_ik as fik

    sc, ik, _ = arm_ik
    ik.clearance.set_points(np.zeros((0, 3)))
    ik.set_felt(None)
    corner, target = np.array([0.735, 0.195, 0.77]), np.array([0.615, -0.015, 0.77])
    q = ik.solve(corner, 0.0, np.asarray(sc.robot.iiwa_q0, float)).q
    ok, phases, _ = ik.plan_move(q, target, 0.0, approach_z=1.03)
    assert ok
    slide, rise = phases[0][1], phases[1][1]
    inward = np.linalg.norm(corner[:2]) - np.linalg.norm(slide[-1][:2])
    assert 0.025 < inward < 0.095 and np.ptp(slide[:, 2]) < 0.002       # in toward the base, level
    assert np.isclose(rise[-1][2], 1.03, atol=0.002) and np.allclose(phases[-1][1][-1], target, atol=0.002)
    monkeypatch.setattr(fik, "INWARD", 0.0)
    ok0, phases0, _ = ik.plan_move(q, target, 0.0, approach_z=1.03)
    assert not ok0 or max(float(p[1][:, 2].max()) for p in phases0) < 1.0   # never over the box
    monkeypatch.setattr(fik, "INWARD", 0.09)
    # a seen object within the finger's reach of that slide: no slide, no crossing over the box
    ik.clearance.set_points(np.array([slide[-1]]))
    ok2, phases2, _ = ik.plan_move(q, target, 0.0, approach_z=1.03)
    assert not ok2 or max(float(p[1][:, 2].max()) for p in phases2) < 1.0


def test_a_placement_from_above_refused_facing_a_tall_column_arrives_turned_away(arm_ik):
    """The yaw a finger is put down with measures nothing: a descent whose other fingers would
    go through a 25 cm column 5 cm ahead is made a quarter or half turn away instead."""
    sc, ik, _ = arm_ik
    ik.set_felt(None)
    q0 = np.asarray(sc.robot.iiwa_q0, float)
    z = sc.table.height + sc.exploration.fingertip_height
    p0 = ik.fingertip_pose(q0).translation()
    target = np.array([p0[0] + 0.06, p0[1], z])
    zs = np.arange(0.005, 0.25, 0.01)
    ik.clearance.set_points(np.c_[np.full((len(zs), 2), target[:2] + [0.05, 0.0]), sc.table.height + zs])
    top = sc.table.height + 0.28
    ok, phases, why = ik.plan_move(q0, target, 0.0, approach_z=top)
    assert ok, why
    q_end = phases[-1][0][-1]
    assert np.allclose(ik.fingertip_pose(q_end).translation(), target, atol=0.003)
    assert abs(np.cos(ik.pad_yaw(q_end))) < 0.05 or np.cos(ik.pad_yaw(q_end)) < -0.95   # not facing +x
    assert max(float(p[1][:, 2].max()) for p in phases) > top - 0.005          # over the column
    assert ik.collision(phases) == ""
