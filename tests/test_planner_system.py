import numpy as np
import pytest

from scenex_drake.core.grid import GridSpec
from scenex_drake.core.planners import PlannerConfig, make_planner
from scenex_drake.systems.planner import STATUS_FIELDS, ExplorationPlanner, reachable_cells

SPEC = GridSpec((3, 4), 0.03, origin=(0.4, -0.06))


@pytest.fixture
def rig():
    planner = ExplorationPlanner(SPEC, make_planner(PlannerConfig("stc")), (0, 0), np.ones(SPEC.shape, bool),
                                 fingertip_z=0.77, budget=50, settle_ticks=2)
    ctx = planner.CreateDefaultContext()
    n = SPEC.size
    fix = {
        "coarse_grid": np.concatenate([np.full(n, 0.5), np.zeros(n)]),
        "grid_version": [0.0], "gp_variance": np.ones(n), "gp_version": [0.0],
        "haptic": [0.0, 0.01, 0.9, 1.0], "at_target": [1.0], "ik_failed": [0.0],
        "blocked": [0.0],
    }
    for name, value in fix.items():
        planner.GetInputPort(name).FixValue(ctx, np.asarray(value, float))
    return planner, ctx


def _tick(planner, ctx, k=1):
    for _ in range(k):
        ctx.SetDiscreteState(planner.EvalUniquePeriodicDiscreteUpdate(ctx))


def _status(planner, ctx):
    return dict(zip(STATUS_FIELDS, planner.GetOutputPort("status").Eval(ctx)))


def test_plans_then_measures_cell_by_cell(rig):
    planner, ctx = rig
    np.testing.assert_allclose(planner.GetOutputPort("p_WF_desired").Eval(ctx), [0.415, -0.045, 0.77])
    _tick(planner, ctx, 3)                    # settle, then plan
    st = _status(planner, ctx)
    assert st["n_replans"] == 1 and st["n_measurements"] == 0
    path = planner.GetOutputPort("path").Eval(ctx)
    assert path[0] == 12 and tuple(path[1:3]) in {(0, 1), (1, 0)}
    first = tuple(int(v) for v in path[1:3])
    x, y = SPEC.cell_center(*first)
    np.testing.assert_allclose(planner.GetOutputPort("p_WF_desired").Eval(ctx), [x, y, 0.77])
    yaw = planner.GetOutputPort("motion_yaw").Eval(ctx)[0]
    assert yaw == pytest.approx(0.0 if first == (0, 1) else np.pi / 2)
    _tick(planner, ctx, 2)                    # the new target must settle before it counts
    assert planner.GetOutputPort("measurement").Eval(ctx)[0] == 0
    _tick(planner, ctx, 1)
    m = planner.GetOutputPort("measurement").Eval(ctx)
    np.testing.assert_allclose(m, [1, first[0], first[1], 0, 0.01, 0.9])


def test_contact_and_ik_failure(rig):
    planner, ctx = rig
    _tick(planner, ctx, 3)
    planner.GetInputPort("haptic").FixValue(ctx, np.array([1.0, 0.95, 0.002, 1.0]))
    _tick(planner, ctx, 3)
    m = planner.GetOutputPort("measurement").Eval(ctx)
    assert m[0] == 1 and m[3] == 1 and m[4] == pytest.approx(0.95)
    st = _status(planner, ctx)
    assert st["n_contacts"] == 1
    # while the pads still feel the contact it does not re-plan
    _tick(planner, ctx, 5)
    assert _status(planner, ctx)["n_replans"] == 1
    # contact gone; the grid now has the measurement (version 1): re-plan
    planner.GetInputPort("haptic").FixValue(ctx, np.array([0.0, 0.01, 0.9, 1.0]))
    planner.GetInputPort("grid_version").FixValue(ctx, [1.0])
    _tick(planner, ctx, 4)
    assert _status(planner, ctx)["n_replans"] == 2
    planner.GetInputPort("ik_failed").FixValue(ctx, [1.0])
    planner.GetInputPort("at_target").FixValue(ctx, [0.0])
    _tick(planner, ctx, 3)
    assert _status(planner, ctx)["n_unreachable"] >= 1


def test_waits_for_vision_and_calibration(rig):
    planner, ctx = rig
    planner.GetInputPort("grid_version").FixValue(ctx, [-1.0])
    _tick(planner, ctx, 5)
    assert _status(planner, ctx)["n_replans"] == 0
    planner.GetInputPort("grid_version").FixValue(ctx, [0.0])
    planner.GetInputPort("haptic").FixValue(ctx, np.array([0.0, 1.0, 1.0, 0.0]))
    _tick(planner, ctx, 5)
    assert _status(planner, ctx)["n_replans"] == 0


def test_reachable_cells_radius():
    spec = GridSpec((2, 3), 0.1, (0.0, 0.0))
    r = reachable_cells(spec, (0.0, 0.0), 0.2)
    # centres (0.05,0.05) (0.15,0.05) (0.25,0.05) / (0.05,0.15) (0.15,0.15) (0.25,0.15)
    np.testing.assert_array_equal(r, [[True, True, False], [True, False, False]])


def test_replans_after_contact_timeout_when_the_pads_stay_pressed(rig):
    planner, ctx = rig                         # period 0.02 s, contact_timeout 1 s = 50 ticks
    _tick(planner, ctx, 3)
    planner.GetInputPort("haptic").FixValue(ctx, np.array([1.0, 0.95, 0.002, 1.0]))
    _tick(planner, ctx, 3)
    planner.GetInputPort("grid_version").FixValue(ctx, [1.0])
    _tick(planner, ctx, 45)
    assert _status(planner, ctx)["n_replans"] == 1
    _tick(planner, ctx, 10)
    assert _status(planner, ctx)["n_replans"] == 2


def test_a_blocked_move_leaves_the_cell_unmeasured_and_unreachable(rig):
    planner, ctx = rig
    _tick(planner, ctx, 3)                     # planned; the finger sets off for the first cell
    first = tuple(int(v) for v in planner.GetOutputPort("path").Eval(ctx)[1:3])
    planner.GetInputPort("at_target").FixValue(ctx, [0.0])
    planner.GetInputPort("blocked").FixValue(ctx, [1.0])
    _tick(planner, ctx, 3)
    st = _status(planner, ctx)
    assert st["n_blocked"] == 1 and st["n_measurements"] == 0 and st["n_unreachable"] == 0
    assert planner.GetOutputPort("measurement").Eval(ctx)[0] == 0
    s = planner.session(ctx)
    assert s.unreachable[first] and (s.row, s.col) == (0, 0)
    # the finger is sent back to its own cell (a new target: the controller
    # clears the flag) and the planner waits for it there
    np.testing.assert_allclose(planner.GetOutputPort("p_WF_desired").Eval(ctx)[:2], SPEC.cell_center(0, 0))
    planner.GetInputPort("blocked").FixValue(ctx, [0.0])
    _tick(planner, ctx, 6)
    assert _status(planner, ctx)["n_replans"] == 1
    # stopped on the way back as well: it re-plans from where it is, around the excluded cell
    planner.GetInputPort("blocked").FixValue(ctx, [1.0])
    _tick(planner, ctx, 1)
    assert _status(planner, ctx)["n_replans"] == 2
    path = planner.GetOutputPort("path").Eval(ctx)
    cells = {tuple(int(v) for v in path[1 + 2 * k: 3 + 2 * k]) for k in range(int(path[0]))}
    everything = {(r, c) for r in range(SPEC.shape[0]) for c in range(SPEC.shape[1])}
    assert cells == everything - {first}  # STC covers the rest, passing its start again
