import numpy as np
import pytest
from ticks import Ticker

from scenex_drake.core.grid import GridSpec
from scenex_drake.core.planners import PlannerConfig, make_planner
from scenex_drake.errors import ScenexError
from scenex_drake.systems.messages import (
    ControllerStatus,
    GpPrediction,
    GridBelief,
    HapticReading,
    MotionStatus,
    TouchEvent,
)
from scenex_drake.systems.planner import ExplorationPlanner, reachable_cells

SPEC = GridSpec((3, 4), 0.03, origin=(0.4, -0.06))
QUIET = HapticReading(calibrated=True, contact=False, log_p_occ=np.log(0.01), log_p_emp=np.log(0.9), frame=0)
PRESS = HapticReading(calibrated=True, contact=True, log_p_occ=np.log(0.95), log_p_emp=np.log(0.002), frame=0, pad=0)


class Rig:
    """The planner with its inputs fixed; the controller's report follows
    the planner's current target with the status in ``self.motion``."""

    def __init__(self, **planner_args):
        planner_args = {"budget": 50, **planner_args}
        self.planner = ExplorationPlanner(SPEC, make_planner(PlannerConfig("stc")), (0, 0),
                                          np.ones(SPEC.shape, bool), fingertip_z=0.77, settle_ticks=2,
                                          **planner_args)
        self.ctx = self.planner.CreateDefaultContext()
        self.motion = MotionStatus.AT_TARGET
        self.reason = lambda target: ""
        self.grid(0)
        self.planner.GetInputPort("gp_prediction").FixValue(
            self.ctx, GpPrediction(np.zeros(SPEC.shape), np.ones(SPEC.shape), np.full(SPEC.shape, 0.5), 0))
        self.haptic(QUIET)
        self.ticker = Ticker(self.planner, self.ctx, 0.02, before_each=self._report)
        assert not self.out("fingertip_target").is_set()  # no target before the first tick with a grid
        self.tick(1)  # chooses the first cell: nothing is known, so the start posture's

    def grid(self, version, relooks=0):
        self.planner.GetInputPort("coarse_grid").FixValue(
            self.ctx, GridBelief(np.full(SPEC.shape, 0.5), np.zeros(SPEC.shape, bool), version, relooks))

    def haptic(self, reading):
        self.planner.GetInputPort("haptic").FixValue(self.ctx, reading)

    def _report(self, ctx):
        target = self.planner.GetOutputPort("fingertip_target").Eval(ctx)
        self.planner.GetInputPort("controller_status").FixValue(
            ctx, ControllerStatus(self.motion, target, self.reason(target)))

    def tick(self, k=1):
        self.ticker.tick(k)

    def out(self, name):
        return self.planner.GetOutputPort(name).Eval(self.ctx)


@pytest.fixture
def rig():
    return Rig()


def test_plans_then_measures_cell_by_cell(rig):
    np.testing.assert_allclose(rig.out("fingertip_target").p_WF, [0.415, -0.045, 0.77])
    rig.tick(3)                    # settle, then plan
    st = rig.out("status")
    assert st.n_replans == 1 and st.n_measurements == 0
    path = rig.out("path").cells
    assert len(path) == 12 and tuple(path[0]) in {(0, 1), (1, 0)}
    first = tuple(int(v) for v in path[0])
    x, y = SPEC.cell_center(*first)
    target = rig.out("fingertip_target")
    np.testing.assert_allclose(target.p_WF, [x, y, 0.77])
    assert target.yaw == pytest.approx(0.0 if first == (0, 1) else np.pi / 2)
    rig.tick(2)                    # the new target must settle before it counts
    assert rig.out("measurement").seq == 0
    rig.tick(1)
    m = rig.out("measurement")
    assert (m.seq, m.cell, m.contact) == (1, first, False)
    assert (m.log_p_occ, m.log_p_emp) == pytest.approx((np.log(0.01), np.log(0.9)))


def test_a_report_about_another_target_is_not_taken(rig):
    rig.tick(3)
    # the controller still reports "at target" about the start cell, not the new target
    start = rig.out("fingertip_target")
    rig.ticker.before_each = None
    rig.planner.GetInputPort("controller_status").FixValue(
        rig.ctx, ControllerStatus(MotionStatus.AT_TARGET, type(start)((0.415, -0.045, 0.77), 0.0)))
    rig.tick(6)
    assert rig.out("status").n_measurements == 0


def test_contact_and_ik_failure(rig):
    rig.tick(3)
    rig.motion = MotionStatus.MOVING
    rig.haptic(PRESS)
    rig.tick(3)
    m = rig.out("measurement")
    assert m.seq == 1 and m.contact and m.log_p_occ == pytest.approx(np.log(0.95))
    assert rig.out("status").n_contacts == 1
    # while the pads still feel the contact it does not re-plan
    rig.motion = MotionStatus.AT_TARGET
    rig.tick(5)
    assert rig.out("status").n_replans == 1
    # contact gone; the grid now has the measurement (version 1): re-plan
    rig.haptic(QUIET)
    rig.grid(1)
    rig.tick(4)
    assert rig.out("status").n_replans == 2
    rig.motion = MotionStatus.IK_FAILED
    rig.tick(3)
    assert rig.out("status").n_unreachable >= 1


def test_first_cell_is_put_down_in_from_above_where_vision_saw_free():
    planner = ExplorationPlanner(SPEC, make_planner(PlannerConfig("stc")), (0, 0), np.ones(SPEC.shape, bool),
                                 fingertip_z=0.77, budget=50, settle_ticks=2)
    ctx = planner.CreateDefaultContext()
    prob = np.full(SPEC.shape, 0.2)
    prob[0, 1] = 0.9                       # an object next to the start posture's cell
    known = np.ones(SPEC.shape, bool)
    known[2, 3] = False
    planner.GetInputPort("coarse_grid").FixValue(ctx, GridBelief(prob, known, 0))
    planner.GetInputPort("gp_prediction").FixValue(
        ctx, GpPrediction(np.zeros(SPEC.shape), np.ones(SPEC.shape), np.full(SPEC.shape, 0.5), 0))
    planner.GetInputPort("haptic").FixValue(ctx, QUIET)
    planner.GetInputPort("controller_status").FixValue(ctx, ControllerStatus())
    ticker = Ticker(planner, ctx, 0.02)
    ticker.tick(1)
    target = planner.GetOutputPort("fingertip_target").Eval(ctx)
    # no cell of a 3 x 4 grid has eight known-free neighbours; of those with no occupied
    # neighbour, (2, 0) is the nearest to the start posture's (0, 0)
    s = planner.session(ctx)
    assert target.approach and (s.row, s.col) == (2, 0)
    np.testing.assert_allclose(target.p_WF, [*SPEC.cell_center(2, 0), 0.77])


def test_waits_for_vision_and_calibration(rig):
    rig.grid(-1)
    rig.tick(5)
    assert rig.out("status").n_replans == 0
    rig.grid(0)
    rig.haptic(HapticReading(calibrated=False))
    rig.tick(5)
    assert rig.out("status").n_replans == 0


def test_reachable_cells_radius():
    spec = GridSpec((2, 3), 0.1, (0.0, 0.0))
    r = reachable_cells(spec, (0.0, 0.0), 0.2)
    # centres (0.05,0.05) (0.15,0.05) (0.25,0.05) / (0.05,0.15) (0.15,0.15) (0.25,0.15)
    np.testing.assert_array_equal(r, [[True, True, False], [True, False, False]])


def test_replans_after_contact_timeout_when_the_pads_stay_pressed(rig):
    rig.tick(3)                     # period 0.02 s, contact_timeout 1 s = 50 ticks
    rig.haptic(PRESS)
    rig.tick(3)
    rig.grid(1)
    rig.tick(45)
    assert rig.out("status").n_replans == 1
    rig.tick(10)
    assert rig.out("status").n_replans == 2


def test_a_blocked_move_leaves_the_cell_unmeasured_and_unreachable(rig):
    rig.tick(3)                     # planned; the finger sets off for the first cell
    first = tuple(int(v) for v in rig.out("path").cells[0])
    rig.motion = MotionStatus.BLOCKED
    rig.tick(3)
    st = rig.out("status")
    assert st.n_blocked == 1 and st.n_measurements == 0 and st.n_unreachable == 0
    assert rig.out("measurement").seq == 0
    s = rig.planner.session(rig.ctx)
    assert s.unreachable[first] and (s.row, s.col) == (0, 0)
    # the finger is sent back to its own cell and the planner waits for it there
    np.testing.assert_allclose(rig.out("fingertip_target").p_WF[:2], SPEC.cell_center(0, 0))
    rig.motion = MotionStatus.MOVING
    rig.tick(6)
    assert rig.out("status").n_replans == 1
    # stopped on the way back as well: it re-plans from where it is, around the excluded cell
    rig.motion = MotionStatus.BLOCKED
    rig.tick(1)
    assert rig.out("status").n_replans == 2
    cells = {tuple(int(v) for v in c) for c in rig.out("path").cells}
    everything = {(r, c) for r in range(SPEC.shape[0]) for c in range(SPEC.shape[1])}
    assert cells == everything - {first}  # STC covers the rest, passing its start again


def test_a_contact_shorter_than_one_planner_period_is_still_recorded(rig):
    from scenex_drake.systems.messages import TouchEvent

    rig.tick(3)
    rig.motion = MotionStatus.MOVING
    # the pads felt something between two planner ticks; by the next tick it is over
    touch = TouchEvent(count=1, frame=7, time=0.07, pad=1, log_p_occ=np.log(0.9), log_p_emp=np.log(0.05),
                       p_WC=(0.4 + 1.2 * 0.03, -0.06 + 0.2 * 0.03, 0.78))   # near corner of cell (0, 1)
    rig.haptic(HapticReading(calibrated=True, contact=False, log_p_occ=np.log(0.01), log_p_emp=np.log(0.9),
                             frame=8, last_touch=touch))
    rig.tick(3)                      # the new target settles first: the contact waits, latched
    m = rig.out("measurement")
    assert m.seq == 1 and m.contact and m.cell == (0, 1) and m.time == pytest.approx(0.07)
    assert m.log_p_occ == pytest.approx(np.log(0.9))
    rig.tick(5)                      # the same latched contact is not counted twice
    assert rig.out("status").n_contacts == 1


def test_a_contact_is_charged_to_the_cell_whose_centre_the_face_covers(rig):
    from scenex_drake.systems.messages import TouchEvent

    rig.tick(3)
    target = tuple(int(v) for v in rig.out("path").cells[0])
    yaw = np.arctan2(target[0], target[1])          # from the start cell (0, 0)
    u = 0.03 * np.array([np.cos(yaw), np.sin(yaw)])
    c11 = np.array(SPEC.cell_center(1, 1))
    # a face met in the near half of cell (1, 1), beside the target: the object covers that
    # cell's centre, so (1, 1) is the occupied one, not the target
    p = c11 - 0.25 * u
    touch = TouchEvent(count=1, frame=7, time=0.07, pad=0, log_p_occ=np.log(0.9), log_p_emp=np.log(0.05),
                       p_WC=(p[0], p[1], 0.78))
    rig.haptic(HapticReading(calibrated=True, contact=True, log_p_occ=np.log(0.9), log_p_emp=np.log(0.05),
                             frame=7, pad=0, last_touch=touch))
    rig.tick(3)
    m = rig.out("measurement")
    assert m.contact and m.cell == (1, 1) and target != (1, 1)
    # a face in the far half of a cell covers the next cell's centre, not its own
    beyond = (1 + int(round(np.sin(yaw))), 1 + int(round(np.cos(yaw))))
    q = c11 + 0.25 * u
    assert rig.planner._charged_cell((q[0], q[1], 0.78), yaw) == beyond
    assert rig.planner._charged_cell((np.nan,) * 3, yaw) is None
    # a side pad: its outward normal, not the direction of travel, points into the object
    side = c11 + 0.0075 * np.array([-1.0, 1.0])
    assert rig.planner._charged_cell((side[0], side[1], 0.78), 0.0) == (1, 1)
    assert rig.planner._charged_cell((side[0], side[1], 0.78), 0.0, (0.0, 1.0, 0.0)) == (2, 1)
    # a pad facing down tells nothing about the side: the direction of travel again
    assert rig.planner._charged_cell((side[0], side[1], 0.78), 0.0, (0.0, 0.3, -0.95)) == (1, 1)


def test_every_k_measurements_the_arm_holds_still_for_a_relook():
    rig = Rig(relook_every=2, relook_z=0.79)
    rig.tick(3)                                   # plan
    first = [tuple(int(v) for v in c) for c in rig.out("path").cells[:3]]
    rig.tick(3)
    assert rig.out("measurement").seq == 1 and rig.out("relook_request")[0] == 0
    rig.grid(1)
    rig.tick(3)
    m = rig.out("measurement")
    assert m.seq == 2 and m.cell == first[1]
    req = rig.out("relook_request")
    x, y = SPEC.cell_center(*first[1])
    np.testing.assert_allclose(req, [1, x, y, 0.79])
    held = rig.out("fingertip_target").p_WF
    np.testing.assert_allclose(held[:2], [x, y])  # the arm stays at the cell it measured
    rig.grid(2)
    rig.tick(20)                                  # the view is not in the grid yet: nothing happens
    assert rig.out("measurement").seq == 2
    np.testing.assert_allclose(rig.out("fingertip_target").p_WF, held)
    rig.grid(2, relooks=1)                        # the re-look reached the grid: on along the path
    rig.tick(1)
    x3, y3 = SPEC.cell_center(*first[2])
    np.testing.assert_allclose(rig.out("fingertip_target").p_WF[:2], [x3, y3])
    rig.tick(3)
    assert rig.out("measurement").seq == 3 and rig.out("relook_request")[0] == 1


def test_a_relook_whose_view_never_comes_holds_the_arm_for_at_most_the_timeout():
    from scenex_drake.systems.planner import RELOOK_TIMEOUT

    rig = Rig(relook_every=2, relook_z=0.79)
    rig.tick(3)
    rig.tick(3)
    rig.grid(1)
    rig.tick(3)
    assert rig.out("measurement").seq == 2 and rig.out("relook_request")[0] == 1
    rig.grid(2)                                   # the view never reaches the grid (relooks stays 0)
    ticks = int(round(RELOOK_TIMEOUT / 0.02))
    rig.tick(ticks - 5)
    assert rig.out("measurement").seq == 2         # still holding
    rig.tick(10)                                  # given up: on along the path
    assert rig.out("measurement").seq >= 3
    assert not rig.out("status").done


def test_stopped_on_the_way_back_after_a_contact_replans_after_the_timeout(rig):
    rig.tick(3)
    rig.motion = MotionStatus.MOVING
    rig.haptic(PRESS)
    rig.tick(3)
    assert rig.out("measurement").contact and rig.out("status").n_replans == 1
    # on its way back to its own cell the pads meet the pushed object: the reflex stops the arm
    # and the controller leaves the contact to the planner, which measures nothing on the way back
    rig.motion = MotionStatus.STOPPED
    rig.haptic(QUIET)
    rig.grid(1)
    rig.tick(20)
    assert rig.out("status").n_replans == 1       # the contact timeout (1 s = 50 ticks) has not passed
    rig.tick(40)
    assert rig.out("status").n_replans == 2       # it plans on from where it stopped


def test_a_contact_asks_for_a_relook_before_the_replan():
    rig = Rig(relook_after_contact=True)
    rig.tick(3)
    rig.tick(2)
    rig.haptic(PRESS)
    rig.tick(1)
    m = rig.out("measurement")
    assert m.contact and rig.out("status").n_replans == 1
    rig.haptic(QUIET)
    rig.grid(m.seq)
    rig.tick(10)                                  # back at its cell and quiet: the re-look, not a plan
    assert rig.out("relook_request")[0] == 1
    assert rig.out("status").n_replans == 1
    rig.grid(m.seq, relooks=1)
    rig.tick(5)
    assert rig.out("status").n_replans == 2


def test_an_exploration_ending_on_a_contact_looks_once_more_before_it_is_done():
    rig = Rig(relook_after_contact=True, budget=1)
    rig.tick(5)
    rig.haptic(PRESS)
    rig.tick(1)
    assert rig.out("measurement").contact
    rig.haptic(QUIET)
    assert not rig.out("status").done
    rig.tick(6)                                   # back at its cell first, then the look
    assert rig.out("relook_request")[0] == 1 and not rig.out("status").done
    rig.grid(1, relooks=1)
    assert rig.out("status").done


def _pocket_grid(rig):
    # everything seen free but (2, 3), walled in by (1, 3) and (2, 2) found occupied
    prob = np.full(SPEC.shape, 0.1)
    known = np.ones(SPEC.shape, bool)
    prob[1, 3] = prob[2, 2] = 0.9
    known[2, 3], prob[2, 3] = False, 0.5
    rig.planner.GetInputPort("coarse_grid").FixValue(rig.ctx, GridBelief(prob, known, 0, 0))


@pytest.mark.parametrize("met", [False, True])
def test_a_walled_in_unknown_cell_is_probed_from_above(met):
    rig = Rig()
    _pocket_grid(rig)
    rig.tick(4)                                     # plan: nothing to slide to, so a probe
    st = rig.out("status")
    target = rig.out("fingertip_target")
    assert target.approach and st.n_measurements == 0
    np.testing.assert_allclose(target.p_WF[:2], SPEC.cell_center(2, 3))
    if met:
        rig.motion = MotionStatus.BLOCKED           # stopped on the way down by what is in the cell
        rig.haptic(HapticReading(calibrated=True, contact=False, log_p_occ=np.log(0.01), log_p_emp=np.log(0.9),
                                 frame=9, last_touch=TouchEvent(count=1, frame=9, time=0.1, pad=0,
                                                                log_p_occ=np.log(0.9), log_p_emp=np.log(0.05))))
    rig.tick(3)
    m = rig.out("measurement")
    assert (m.seq, m.cell, m.contact) == (1, (2, 3), met)
    want = (np.log(0.9), np.log(0.05)) if met else (np.log(0.01), np.log(0.9))
    assert (m.log_p_occ, m.log_p_emp) == pytest.approx(want)
    assert rig.out("status").n_measurements == 1


def test_an_exploration_that_stops_measuring_ends_after_the_stall_timeout(caplog):
    rig = Rig(stall_timeout=1.0)
    rig.tick(6)
    assert rig.out("status").n_measurements >= 1 and not rig.out("status").done
    rig.motion = MotionStatus.MOVING                 # the arm never gets anywhere again
    rig.tick(40)                                     # 0.8 s: not yet
    assert not rig.out("status").done
    with caplog.at_level("WARNING", logger="scenex_drake.exploration"):
        rig.tick(15)
    assert rig.out("status").done
    assert "no measurement for 1 s" in caplog.text


def test_a_probe_stopped_late_in_a_long_descent_is_a_contact_not_a_replan():
    # the descent from the approach height outlasts the contact timeout (1 s); the reflex
    # stop at its end must wait for the controller's verdict, not re-plan (and hop) mid-stop
    rig = Rig()
    _pocket_grid(rig)
    rig.tick(4)
    assert rig.out("fingertip_target").approach
    plans = rig.out("status").n_replans
    rig.motion = MotionStatus.MOVING
    rig.tick(100)                                   # 2 s on the way down
    rig.motion = MotionStatus.STOPPED               # the reflex: within the controller's grace
    rig.tick(3)
    st = rig.out("status")
    assert (st.n_measurements, st.n_replans) == (0, plans)
    np.testing.assert_allclose(rig.out("fingertip_target").p_WF[:2], SPEC.cell_center(2, 3))
    rig.motion = MotionStatus.BLOCKED               # the controller's verdict after the grace
    rig.tick(2)
    m = rig.out("measurement")
    assert (m.seq, m.cell, m.contact) == (1, (2, 3), True)


def test_an_arm_no_plan_can_move_ends_the_exploration_instead_of_giving_up_every_cell(caplog):
    # every plan fails at the arm's own pose: the same reason, word for word, whatever the target
    rig = Rig()
    rig.motion = MotionStatus.IK_FAILED
    rig.reason = lambda target: "collision: f1_proximal would come within 2 mm, with the fingertip at [0.7, 0.2]"
    with caplog.at_level("WARNING", logger="scenex_drake.exploration"):
        rig.tick(40)
    st = rig.out("status")
    assert st.done and st.n_unreachable == 2 and "cannot leave its pose" in caplog.text
    # a reason that names each target (the cells are the trouble) gives them up one by one
    rig2 = Rig()
    rig2.motion = MotionStatus.IK_FAILED
    rig2.reason = lambda target: f"no IK at {np.round(target.p_WF, 3).tolist()}"
    rig2.tick(80)
    assert rig2.out("status").n_unreachable > 3
    # an IK failure names no place: the same words for every cell prove nothing about the pose
    rig3 = Rig()
    rig3.motion = MotionStatus.IK_FAILED
    rig3.reason = lambda target: "IK found no solution (SNOPT: kInfeasibleConstraints)"
    rig3.tick(80)
    assert rig3.out("status").n_unreachable > 3


def test_a_cell_beside_a_believed_object_is_swept_into_gently():
    from scenex_drake.systems.planner import beside_believed_object

    prob, known = np.full(SPEC.shape, 0.5), np.zeros(SPEC.shape, bool)
    prob[2, 3], known[2, 3] = 0.95, True            # vision saw an object in the far corner
    prob[0, 3] = 0.95                               # believed occupied but unknown: not an object yet
    assert beside_believed_object(prob, known, (1, 2)) and beside_believed_object(prob, known, (2, 2))
    assert not beside_believed_object(prob, known, (2, 3))    # the cell itself is not its own neighbour
    assert not beside_believed_object(prob, known, (0, 1)) and not beside_believed_object(prob, known, (0, 2))
    with pytest.raises(ScenexError, match="speed_near_objects"):
        Rig(speed_near_objects=0.0)
    rig = Rig(speed_near_objects=0.4)
    rig.planner.GetInputPort("coarse_grid").FixValue(rig.ctx, GridBelief(prob, known, 0, 0))
    seen = {}
    for _ in range(120):
        rig.tick(1)
        t = rig.out("fingertip_target")
        r, c = (int(v) for v in np.floor((np.asarray(t.p_WF[:2]) - SPEC.origin) / SPEC.resolution)[::-1])
        seen[(r, c)] = t.speed_scale
    near = {(1, 2), (1, 3), (2, 2)}
    assert near <= set(seen) and len(seen) >= 8
    assert all(s == (0.4 if cell in near else 1.0) for cell, s in seen.items()), seen
    # off (the default): every sweep at the full speed
    plain = Rig()
    plain.planner.GetInputPort("coarse_grid").FixValue(plain.ctx, GridBelief(prob, known, 0, 0))
    plain.tick(40)
    assert plain.out("fingertip_target").speed_scale == 1.0
