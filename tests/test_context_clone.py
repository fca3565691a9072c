"""Every mutable thing lives in the Context: a closed-loop context cloned in
the middle of a run and advanced beside the original gives the same run."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, InitializeParams, Simulator, SimulatorConfig

from scenex_drake.sim.closed_loop import build_closed_loop
from scenex_drake.sim.scenario import load_scenario
from scenex_drake.sim.vision_sim import run_vision_phase

SCENE = Path(__file__).parent / "data" / "small_closed_loop.yaml"


def _simulator(diagram, context):
    """A Simulator with a fixed-step integrator: an error-controlled one (Drake's
    default RK3) keeps its step-size history in the Simulator, not in the Context,
    so a fresh Simulator on a clone may sub-step the controller's integral term
    differently (seen: 6e-13 in one log-odds cell once the turns got faster)."""
    sim = Simulator(diagram, context)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme="explicit_euler", start_time=context.get_time()), sim)
    return sim


def _snapshot(loop, context):
    est = loop.grid_estimator
    grids = est.grids_from_context(est.GetMyContextFromRoot(context))
    p_ctx = loop.planner.GetMyContextFromRoot(context)
    station = loop.station.diagram
    return {
        "coarse": grids.coarse.logodds.copy(),
        "fine": grids.fine.logodds.copy(),
        "measurement": loop.planner.GetOutputPort("measurement").Eval(p_ctx),
        "status": loop.planner.GetOutputPort("status").Eval(p_ctx),
        "gp": loop.gp_predictor.GetOutputPort("prediction").Eval(loop.gp_predictor.GetMyContextFromRoot(context)),
        "iiwa": station.GetOutputPort("iiwa_state").Eval(station.GetMyContextFromRoot(context)).copy(),
    }


@pytest.mark.slow
def test_a_cloned_context_runs_the_same_exploration():
    scenario = load_scenario(SCENE)
    loop = build_closed_loop(scenario, None, strategy="stc", budget=12)
    diagram = loop.diagram
    context = diagram.CreateDefaultContext()
    run_vision_phase(diagram, context, loop.station, loop.vision, scenario, progress=False)
    original = _simulator(diagram, context)
    original.Initialize()
    original.AdvanceTo(context.get_time() + 9.0)  # the first cell is approached from above: ~3.5 s
    mid = _snapshot(loop, context)
    assert mid["status"].n_measurements >= 2   # the clone is taken in the middle of the touch phase
    clone_ctx = context.Clone()
    clone = _simulator(diagram, clone_ctx)
    clone.Initialize(InitializeParams(suppress_initialization_events=True))  # it is mid-run, not a new start
    t_end = context.get_time() + 3.0
    original.AdvanceTo(t_end)
    clone.AdvanceTo(t_end)
    a, b = _snapshot(loop, context), _snapshot(loop, clone_ctx)
    assert a["status"].n_measurements > mid["status"].n_measurements   # both went on measuring ...
    assert a["measurement"] == b["measurement"] and a["status"] == b["status"]   # ... identically
    np.testing.assert_array_equal(a["coarse"], b["coarse"])
    np.testing.assert_array_equal(a["fine"], b["fine"])
    np.testing.assert_allclose(a["gp"].probability, b["gp"].probability, atol=1e-12)
    np.testing.assert_allclose(a["iiwa"], b["iiwa"], atol=1e-9)
    assert a["gp"].version == b["gp"].version
