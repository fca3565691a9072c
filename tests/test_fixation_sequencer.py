"""The vision phase in time: sequencing logic, the FixationSequencer system, and the station run."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from scenex_drake import DIAGRAMS_DIR
from scenex_drake.systems.fixation_sequencer import FixationSequencer
from scenex_drake.vision import sequencing as sq

LOOKS = [sq.Look((0.2, 0.5), (0.6, 0.1, 0.8), 0), sq.Look((-0.1, 0.6), (0.6, -0.1, 0.8), 1)]
P = sq.SequencerParams(speed=1.0, position_tolerance=0.01, velocity_tolerance=0.01, settle_time=0.05, timeout=1.0)


def _run(state, q_of, views_of, t_end, dt=0.01, plan=None):
    """Steps the state machine with the head at q_of(cmd) and views_of(captures) views done."""
    t, trace = 0.0, []
    while t < t_end and not state.done:
        state = sq.step(state, t, dt, q_of(np.asarray(state.command)), np.zeros(2), views_of(state.captures), P, plan)
        trace.append((t, np.asarray(state.command), state.phase, state.captures))
        t += dt
    return state, trace


def test_command_ramps_at_the_speed_limit_then_one_capture_per_look():
    state, trace = _run(sq.start(LOOKS, (0.0, 0.0)), lambda c: c, lambda n: n, 5.0)
    assert state.done and state.captures == 2 and state.timeouts == 0
    cmds = np.array([c for _, c, _, _ in trace])
    steps = np.abs(np.diff(cmds, axis=0)).max(axis=1)
    assert steps.max() <= 1.0 * 0.01 + 1e-12  # never a jump: at most speed * dt per tick
    # the first capture waits for the 0.5 rad tilt ramp (0.5 s) and 0.05 s of settling
    t_first = next(t for t, _, _, n in trace if n == 1)
    assert 0.54 <= t_first <= 0.58
    assert [round(e[2], 6) for e in state.log] == [0.2, -0.1]


def test_capture_waits_for_the_view_to_be_projected_and_plan_runs_once():
    calls = []

    def plan():
        calls.append(1)
        return [sq.Look((0.0, 0.7), (0.5, 0.0, 0.8), 2)]
    state, _ = _run(sq.start(LOOKS[:1], (0.2, 0.5)), lambda c: c, lambda n: 0, 2.0, plan=plan)
    assert state.phase == sq.CAPTURE and state.captures == 1 and not calls  # no view projected yet
    state, _ = _run(state, lambda c: c, lambda n: n, 5.0, plan=plan)
    assert state.done and len(calls) == 1 and len(state.looks) == 2 and state.captures == 2
    # re-looks (the touch issue): appended looks start the sequence again
    state = sq.add_looks(state, [sq.Look((0.1, 0.6), index=3)])
    assert state.phase == sq.MOVE and not state.done


def test_a_head_that_never_settles_is_captured_on_the_timeout():
    state, trace = _run(sq.start(LOOKS[:1], (0.2, 0.5)), lambda c: c + 0.05, lambda n: n, 5.0)
    assert state.done and state.timeouts == 1
    assert abs(state.log[0][0] - 1.0) < 0.02  # settle began at t = 0 (already at the look), timeout 1 s


def test_sequencer_system_commands_and_requests_captures():
    seq = FixationSequencer(LOOKS, (0.0, 0.0), params=P, period=0.01)
    sim = Simulator(seq)
    ctx = sim.get_mutable_context()
    seq.GetInputPort("head_state").FixValue(ctx, np.r_[0.2, 0.5, 0.0, 0.0])  # the head sits at look 0
    seq.GetInputPort("view_count").FixValue(ctx, [0.0])
    assert np.allclose(seq.GetOutputPort("head_position").Eval(ctx), [0.0, 0.0])
    sim.AdvanceTo(0.2)
    cmd = seq.GetOutputPort("head_position").Eval(ctx)
    # 20 ticks (t = 0 ... 0.19) at 1 rad/s along the straight line to (0.2, 0.5): tilt 0.2 rad, pan 0.4 of it
    assert np.allclose(cmd, [0.08, 0.2], atol=1e-9)
    sim.AdvanceTo(0.8)
    assert seq.GetOutputPort("capture_request").Eval(ctx)[0] == 1
    assert np.allclose(seq.GetOutputPort("fixation").Eval(ctx), [0.6, 0.1, 0.8, 0, 0])
    assert seq.GetOutputPort("vision_done").Eval(ctx)[0] == 0
    seq.GetInputPort("view_count").FixValue(ctx, [1.0])
    seq.GetInputPort("head_state").FixValue(ctx, np.r_[-0.1, 0.6, 0.0, 0.0])
    sim.AdvanceTo(1.5)
    assert seq.GetOutputPort("capture_request").Eval(ctx)[0] == 2
    seq.GetInputPort("view_count").FixValue(ctx, [2.0])
    sim.AdvanceTo(1.6)
    assert seq.GetOutputPort("vision_done").Eval(ctx)[0] == 1
    # a re-look: the same system serves it, vision is not done until it is made
    seq.request_looks(ctx, [sq.Look((-0.1, 0.6), (0.5, 0.0, 0.8), 2)])
    assert seq.GetOutputPort("vision_done").Eval(ctx)[0] == 0
    sim.AdvanceTo(1.9)
    assert seq.GetOutputPort("capture_request").Eval(ctx)[0] == 3
    assert np.allclose(seq.GetOutputPort("fixation").Eval(ctx), [0.5, 0.0, 0.8, 2, 0])


@pytest.mark.slow
def test_vision_phase_in_the_simulator_moves_the_head_continuously():
    from scenex_drake.core.metrics import auc
    from scenex_drake.sim.scenario import load_scenario
    from scenex_drake.sim.vision import object_footprints
    from scenex_drake.sim.vision_sim import simulate_vision

    scenario = load_scenario(DIAGRAMS_DIR / "tabletop_paper_demo.yaml")
    run = simulate_vision(scenario, progress=False, log_head=True)
    t, x = run.head_log
    dq = np.abs(np.diff(x[:2], axis=1)).max()
    print(f"vision took {run.sim_time:.2f} s simulated; largest head step {dq:.2e} rad per "
          f"{np.diff(t).max() * 1e3:.1f} ms; looks captured at {[round(e[0], 2) for e in run.sequence.log]}")
    assert run.sequence.done and run.sequence.captures == 2 and run.sequence.timeouts == 0
    assert dq < 2.0 * scenario.plant.time_step  # no teleport: under 2 rad/s over one plant step (1.05 seen)
    assert run.sim_time > 0.3  # vision costs simulated time
    # both captures happened at the looks' pan/tilt, settled
    for (_, _k, pan, tilt), f in zip(run.sequence.log, scenario.head.fixations):
        assert np.allclose([pan, tilt], scenario.head.pan_tilt(f), atol=0.01)
    spec = scenario.grid.coarse_spec()
    truth = np.zeros(spec.shape, bool)
    for m in object_footprints(scenario, spec, run.station.object_configs).values():
        truth |= m
    a = auc(run.coarse.prob().ravel(), truth.ravel())
    print(f"planning grid AUC {a:.3f}, known {run.coarse.observed.mean():.3f}, objects found {run.objects_found}")
    assert a >= 0.92 and run.objects_found == 2
    fp = object_footprints(scenario, run.fine.spec, run.station.object_configs)
    assert not run.fine.observed[fp["hidden_cylinder"]].any()
    # the grid is offered to the GridEstimator only now that vision is done
    proj = run.systems.projection
    assert proj.GetOutputPort("vision_grid").Eval(proj.GetMyContextFromRoot(run.context))[-1] == 1.0


def test_a_relook_request_appends_a_look_at_the_point():
    aimed = []

    def aim(p):
        aimed.append(p)
        return (-0.1, 0.6)
    seq = FixationSequencer(LOOKS[:1], (0.2, 0.5), params=P, period=0.01, aim=aim)
    sim = Simulator(seq)
    ctx = sim.get_mutable_context()
    seq.GetInputPort("head_state").FixValue(ctx, np.r_[0.2, 0.5, 0.0, 0.0])
    seq.GetInputPort("view_count").FixValue(ctx, [1.0])
    seq.GetInputPort("relook_request").FixValue(ctx, np.r_[0.0, np.full(3, np.nan)])
    sim.AdvanceTo(0.5)
    assert seq.GetOutputPort("vision_done").Eval(ctx)[0] == 1 and not aimed
    seq.GetInputPort("relook_request").FixValue(ctx, [1.0, 0.5, 0.1, 0.79])
    sim.AdvanceTo(0.52)
    assert aimed == [(0.5, 0.1, 0.79)]                  # one look per request, not one per tick
    assert seq.GetOutputPort("vision_done").Eval(ctx)[0] == 0
    np.testing.assert_allclose(seq.GetOutputPort("fixation").Eval(ctx)[:3], [0.5, 0.1, 0.79])
    seq.GetInputPort("head_state").FixValue(ctx, np.r_[-0.1, 0.6, 0.0, 0.0])
    sim.AdvanceTo(1.5)
    assert seq.GetOutputPort("capture_request").Eval(ctx)[0] == 2
    seq.GetInputPort("view_count").FixValue(ctx, [2.0])
    sim.AdvanceTo(1.6)
    assert seq.GetOutputPort("vision_done").Eval(ctx)[0] == 1 and seq.state_of(ctx).relooks == 1
