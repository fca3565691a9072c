"""ContactDetector LeafSystem: calibration, Eq. 1 / Eq. 3 outputs, false alarms, a 0.5 N press."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.primitives import LogVectorOutput
from tactile_rig import build_rig

from scenex_drake.core.haptic import HapticConfig, NoiseProfile, mahalanobis, threshold
from scenex_drake.errors import ScenexError
from scenex_drake.systems.contact_detector import ContactDetector


def _out(det, ctx, name):
    return det.GetOutputPort(name).Eval(ctx)


def _calibrate(det, ctx, frames, period=0.01):
    """Feeds ``frames`` to pad ``a`` one detector tick each; returns ``event(t)``, one more tick at t."""
    def event(t):
        ctx.SetTime(t)
        ctx.get_mutable_discrete_state().SetFrom(det.EvalUniquePeriodicDiscreteUpdate(ctx))

    for i, f in enumerate(frames):
        det.GetInputPort("a_pressure").FixValue(ctx, f)
        event(period * (i + 1))
    return event


def test_calibrates_then_reports_distances_and_likelihoods():
    det = ContactDetector({"a": 3, "b": 2}, period=0.01, n_calibration=10)
    assert det.get_name() == "contact_detector"
    ctx = det.CreateDefaultContext()
    rng = np.random.default_rng(0)
    fa = rng.normal(100.0, 5.0, (10, 3))
    fb = rng.normal(-20.0, 2.0, (10, 2))
    for i in range(10):
        det.GetInputPort("a_pressure").FixValue(ctx, fa[i])
        det.GetInputPort("b_pressure").FixValue(ctx, fb[i])
        # not calibrated yet: no contact, uninformative likelihoods, whatever the frame
        assert _out(det, ctx, "calibrated")[0] == 0.0
        assert _out(det, ctx, "contact")[0] == 0.0
        assert _out(det, ctx, "fired_pad")[0] == -1.0
        np.testing.assert_array_equal(_out(det, ctx, "likelihoods"), [1.0, 1.0])
        ctx.SetTime(0.01 * (i + 1))
        ctx.get_mutable_discrete_state().SetFrom(det.EvalUniquePeriodicDiscreteUpdate(ctx))
    assert _out(det, ctx, "calibrated")[0] == 1.0
    phi = _out(det, ctx, "thresholds")
    q = HapticConfig().quantile
    np.testing.assert_allclose(phi, [threshold(3, q, 10), threshold(2, q, 10)])
    pa, pb = NoiseProfile.fit(fa), NoiseProfile.fit(fb)
    prof = det.profiles(ctx)
    np.testing.assert_allclose(prof[0].mean, fa.mean(axis=0))
    np.testing.assert_allclose(prof[1].cov, pb.cov)
    # a frame at the mean of a, and 12 sigma off on b's first taxel
    ha = fa.mean(axis=0)
    hb = fb.mean(axis=0) + np.array([12.0 * fb[:, 0].std(ddof=1), 0.0])
    ctx.SetTime(0.11)  # the next sample
    det.GetInputPort("a_pressure").FixValue(ctx, ha)
    det.GetInputPort("b_pressure").FixValue(ctx, hb)
    d = _out(det, ctx, "distances")
    np.testing.assert_allclose(d, [mahalanobis(ha, pa), mahalanobis(hb, pb)], atol=1e-9)
    assert d[0] == pytest.approx(0.0, abs=1e-9) and d[1] == pytest.approx(12.0)
    np.testing.assert_array_equal(_out(det, ctx, "pad_contact"), [0.0, 1.0])
    assert _out(det, ctx, "contact")[0] == 1.0
    assert _out(det, ctx, "fired_pad")[0] == 1.0
    # Eq. 3 of the pad that fired, and the flat P(h|occ) = exp(-phi/2)
    np.testing.assert_allclose(_out(det, ctx, "likelihoods"), [np.exp(-phi[1] / 2), np.exp(-12.0 / 2)])
    # back at the means: no contact, and P(h|occ) < P(h|emp) (evidence for empty)
    det.GetInputPort("b_pressure").FixValue(ctx, fb.mean(axis=0))
    assert _out(det, ctx, "contact")[0] == 0.0 and _out(det, ctx, "fired_pad")[0] == -1.0
    p_occ, p_emp = _out(det, ctx, "likelihoods")
    assert p_emp == pytest.approx(1.0, abs=1e-9) and p_occ < p_emp
    # a further event changes no profile (it only counts the frame)
    before = [p.mean.copy() for p in det.profiles(ctx)], _out(det, ctx, "thresholds").copy()
    ctx.get_mutable_discrete_state().SetFrom(det.EvalUniquePeriodicDiscreteUpdate(ctx))
    for p, mean in zip(det.profiles(ctx), before[0]):
        np.testing.assert_array_equal(p.mean, mean)
    np.testing.assert_array_equal(_out(det, ctx, "thresholds"), before[1])


def test_bad_arguments():
    with pytest.raises(ScenexError, match="n_calibration"):
        ContactDetector({"a": 3}, n_calibration=3)
    with pytest.raises(ScenexError, match="period"):
        ContactDetector({"a": 3}, period=-1.0)


def test_false_contact_rate_over_1000_no_contact_frames():
    period, n_cal, n_frames = 0.002, 50, 1000
    builder, plant, ta, det, joint = build_rig(period=period, noise_std=200.0, seed=11, n_calibration=n_cal)
    log = LogVectorOutput(det.GetOutputPort("pad_contact"), builder, publish_period=period)
    cal_log = LogVectorOutput(det.GetOutputPort("calibrated"), builder, publish_period=period)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    joint.set_translation(plant.GetMyMutableContextFromRoot(ctx), 0.05)  # 5 cm above the box
    plant.get_actuation_input_port().FixValue(plant.GetMyMutableContextFromRoot(ctx), [0.0])
    sim.AdvanceTo((n_cal + 1 + n_frames) * period + 0.5 * period)
    flags = log.FindLog(ctx).data()
    calibrated = cal_log.FindLog(ctx).data()[0] > 0
    frames = flags[:, calibrated]
    assert frames.shape[1] >= n_frames
    # phi is the (1 - 1e-6) quantile of the profile's distances: over 1000 frames not one may fire
    assert int(frames.any(axis=0).sum()) == 0
    assert ta.GetOutputPort("distal_pressure").Eval(ta.GetMyContextFromRoot(ctx)).std() == pytest.approx(200, rel=0.2)


def test_half_newton_press_detected_within_20_ms_on_the_pressed_pad():
    builder, plant, ta, det, joint = build_rig(period=0.01, noise_std=200.0, seed=2, n_calibration=50)
    log = LogVectorOutput(det.GetOutputPort("pad_contact"), builder, publish_period=1e-3)
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    joint.set_translation(pctx, 1e-4)  # 0.1 mm above the box
    plant.get_actuation_input_port().FixValue(pctx, [0.0])
    t_press = 0.6
    sim.AdvanceTo(t_press)
    dctx = det.GetMyContextFromRoot(ctx)
    assert det.GetOutputPort("calibrated").Eval(dctx)[0] == 1.0
    plant.get_actuation_input_port().FixValue(pctx, [-0.5])
    sim.AdvanceTo(t_press + 0.05)
    data, t = log.FindLog(ctx).data(), log.FindLog(ctx).sample_times()
    fired = data.any(axis=0)
    assert not fired[t <= t_press].any()
    t_detect = t[np.argmax(fired)]
    assert fired.any() and t_detect - t_press <= 0.020
    # the pressed pad is the distal one (port order: proximal, distal), never the side pad
    assert not data[0].any()
    assert data[1, t >= t_detect].all()
    d = det.GetOutputPort("distances").Eval(dctx)
    phi = det.GetOutputPort("thresholds").Eval(dctx)
    assert d[1] > 2 * phi[1] and d[0] < phi[0]


def test_station_sweep_into_a_block_fires_the_pad_facing_the_motion():
    """The exploring finger (f3, pads facing +x) sweeps +x at 2 cm over the
    table, inside the sweepable band of the default scenario, into a 10 cm
    block: no contact before its pads touch, then the distal pad fires (the proximal pad is above the block)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource

    from scenex_drake.sim.models import FINGERTIP_FRAME
    from scenex_drake.sim.scenario import ObjectConfig, Scenario
    from scenex_drake.sim.station import build_station
    from scenex_drake.sim.touch import add_touch, sweep_trajectory

    sc = Scenario()
    sc.objects = [ObjectConfig(name="block", shape="box", size=[0.06, 0.08, 0.10], position=[0.54, 0.25], mass=0.5)]
    station = build_station(sc)
    z = sc.table.height + 0.02
    t_start, speed = 0.55, 0.05  # calibration (50 frames at 100 Hz) ends at 0.51 s
    traj, q_start = sweep_trajectory(station.arm_plant, sc.robot.iiwa_q0, [0.47, 0.25, z], [0.52, 0.25, z],
                                     t_start, speed)
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    tactile, det = add_touch(builder, station, sc.touch)
    src = builder.AddSystem(TrajectorySource(traj))
    builder.Connect(src.get_output_port(), station.diagram.GetInputPort("iiwa_position"))
    sim = Simulator(builder.Build())
    ctx = sim.get_mutable_context()
    sctx = station.diagram.GetMyMutableContextFromRoot(ctx)
    station.diagram.GetInputPort("head_position").FixValue(sctx, sc.head.pan_tilt(sc.head.fixations[0]))
    pctx = station.plant.GetMyMutableContextFromRoot(ctx)
    station.plant.SetPositions(pctx, station.iiwa, q_start)
    desired = station.diagram.GetSubsystemByName("iiwa_desired_state")
    desired.set_initial_position(desired.GetMyMutableContextFromRoot(ctx), q_start)
    dctx = det.GetMyContextFromRoot(ctx)
    tip = station.plant.GetFrameByName(FINGERTIP_FRAME)
    pads = {g for g in station.scene_graph.model_inspector().GetAllGeometryIds()
            if station.scene_graph.model_inspector().GetName(g).split("::")[-1] in ("f3_proximal_pad", "f3_distal_pad")}
    rows = []  # t, fingertip x, geometric pad contact, detector pad flags
    t = 0.0
    while t < 1.3:
        t = round(t + 0.01, 3)
        sim.AdvanceTo(t)
        cr = station.plant.get_contact_results_output_port().Eval(pctx)
        touching = any({cr.hydroelastic_contact_info(i).contact_surface().id_M(),
                        cr.hydroelastic_contact_info(i).contact_surface().id_N()} & pads
                       for i in range(cr.num_hydroelastic_contacts()))
        rows.append((t, tip.CalcPoseInWorld(pctx).translation()[0], touching,
                     det.GetOutputPort("pad_contact").Eval(dctx).copy()))
        if det.GetOutputPort("contact").Eval(dctx)[0] > 0 and t > rows[0][0] + 0.05 and len(rows) > 3 \
                and all(r[3].any() for r in rows[-3:]):
            break
    times = np.array([r[0] for r in rows])
    x = np.array([r[1] for r in rows])
    touching = np.array([r[2] for r in rows])
    flags = np.array([r[3] for r in rows])
    fired = flags.any(axis=1)
    assert det.GetOutputPort("calibrated").Eval(dctx)[0] == 1.0
    assert touching.any() and fired.any()
    t_touch, t_fire = times[np.argmax(touching)], times[np.argmax(fired)]
    assert t_touch <= t_fire <= t_touch + 0.03  # nothing before the touch, then within 3 frames
    # the block's near face is at x = 0.51; the pad surface is 14 mm ahead of the finger axis
    assert 0.49 < x[np.argmax(fired)] < 0.502
    assert not flags[:, 0].any() and flags[fired, 1].all()  # distal pad only


def test_min_consecutive_frames_rejects_a_lone_outlier():
    det = ContactDetector({"a": 2}, period=0.01, n_calibration=8, min_consecutive=2)
    ctx = det.CreateDefaultContext()
    frames = np.random.default_rng(1).normal(50.0, 3.0, (8, 2))
    event = _calibrate(det, ctx, frames)
    outlier = frames.mean(axis=0) + np.array([20.0 * frames[:, 0].std(ddof=1), 0.0])
    det.GetInputPort("a_pressure").FixValue(ctx, outlier)
    assert _out(det, ctx, "pad_contact")[0] == 1.0          # the pad exceeds phi ...
    assert _out(det, ctx, "contact")[0] == 0.0              # ... but one frame is not a contact
    assert _out(det, ctx, "fired_pad")[0] == -1.0
    p_occ, p_emp = _out(det, ctx, "likelihoods")
    assert p_occ == pytest.approx(p_emp)                    # and it is no evidence either way
    h = _out(det, ctx, "haptic")
    assert h.calibrated and not h.contact and h.log_p_occ == h.log_p_emp
    event(0.1)                                              # the detector ticks: the frame is counted once
    assert _out(det, ctx, "contact")[0] == 0.0
    event(0.1)                                              # an identical tick on the same frame counts nothing
    assert _out(det, ctx, "contact")[0] == 0.0
    ctx.SetTime(0.11)                                       # the next frame (sample index 11) ...
    det.GetInputPort("a_pressure").FixValue(ctx, outlier)   # ... identical to the last: still a second frame
    assert _out(det, ctx, "contact")[0] == 1.0              # a second exceeding frame: contact
    p_occ, p_emp = _out(det, ctx, "likelihoods")
    assert p_occ > p_emp
    h = _out(det, ctx, "haptic")
    assert h.contact and h.pad == 0 and h.log_p_occ > h.log_p_emp
    event(0.11)
    touch = _out(det, ctx, "haptic").last_touch             # latched when the detector ticks on it
    assert touch.count == 1 and touch.frame == 11 and touch.time == pytest.approx(0.11) and touch.pad == 0
    det.GetInputPort("a_pressure").FixValue(ctx, frames.mean(axis=0))
    ctx.SetTime(0.12)
    event(0.12)
    kept = _out(det, ctx, "haptic").last_touch                # kept after the contact is over
    assert (kept.count, kept.frame, kept.log_p_occ) == (touch.count, touch.frame, touch.log_p_occ)
    ctx.SetTime(0.13)
    det.GetInputPort("a_pressure").FixValue(ctx, outlier)
    assert _out(det, ctx, "contact")[0] == 0.0              # the run starts again
    # a press thousands of sigmas out: linear likelihoods underflow, the log ones stay finite
    event(0.13)
    ctx.SetTime(0.14)
    det.GetInputPort("a_pressure").FixValue(ctx, frames.mean(axis=0) + [1e4 * frames[:, 0].std(ddof=1), 0.0])
    h = _out(det, ctx, "haptic")
    assert h.contact and np.isfinite(h.log_p_occ) and np.isfinite(h.log_p_emp) and h.log_p_emp < -1e3
    with pytest.raises(ScenexError, match="min_consecutive"):
        ContactDetector({"a": 2}, min_consecutive=0)


def test_a_confirmed_contact_is_latched_with_its_point_and_the_pads_outward_normal():
    from pydrake.common.value import AbstractValue
    from pydrake.math import RigidTransform, RollPitchYaw

    from scenex_drake.core.tactile import TaxelGrid

    grid = TaxelGrid(rows=2, cols=2, pitch=0.01)
    # the pad's frame P on body 1: normal (P's z) turned to world +y, P's origin 5 cm up body 1's z
    X_BP = RigidTransform(RollPitchYaw(-np.pi / 2, 0.0, 0.0), [0.0, 0.0, 0.05])
    det = ContactDetector({"a": 4}, period=0.01, n_calibration=8, pad_frames=[(1, X_BP)], pad_grids=[grid])
    ctx = det.CreateDefaultContext()
    X_WB = RigidTransform([0.5, -0.1, 0.7])
    det.GetInputPort("body_poses").FixValue(ctx, AbstractValue.Make([RigidTransform(), X_WB]))
    frames = np.random.default_rng(2).normal(10.0, 1.0, (8, 4))
    event = _calibrate(det, ctx, frames)
    press = frames.mean(axis=0).copy()
    press[3] += 200.0                      # taxel (1, 1) only: its centre is the centroid
    ctx.SetTime(0.09)
    det.GetInputPort("a_pressure").FixValue(ctx, press)
    event(0.09)
    touch = _out(det, ctx, "haptic").last_touch
    assert touch.count == 1 and touch.pad == 0
    np.testing.assert_allclose(touch.n_W, [0.0, 1.0, 0.0], atol=1e-12)
    want = X_WB @ X_BP @ np.array([*grid.taxel_center(1, 1), 0.0])
    np.testing.assert_allclose(touch.p_WC, want, atol=1e-12)
    assert touch.p_WC[2] == pytest.approx(0.7 + 0.05 - 0.005)    # P's y (along) is world -z


def _held_offset_run(window, n_frames=20, fraction=0.5):
    """Calibrates on noise, then holds the input at mu + an offset whose one-frame distance is
    ``fraction`` of phi; returns (phi, frame indices at which ``contact`` read 1)."""
    det = ContactDetector({"a": 2}, period=0.01, n_calibration=30, min_consecutive=2, window=window)
    ctx = det.CreateDefaultContext()
    frames = np.random.default_rng(4).normal(50.0, 3.0, (30, 2))
    event = _calibrate(det, ctx, frames)
    prof = det.profiles(ctx)[0]
    phi = float(_out(det, ctx, "thresholds")[0])
    held = prof.mean + prof.chol @ np.array([fraction * phi, 0.0])
    fired = []
    for j in range(1, n_frames + 1):
        t = 0.30 + 0.01 * j
        ctx.SetTime(t)
        det.GetInputPort("a_pressure").FixValue(ctx, held)
        # the frame's distance until the window holds W frames of the offset, then the mean's, sqrt(W) times it
        expected = np.sqrt(window) * fraction * phi if j >= window > 1 else fraction * phi
        assert _out(det, ctx, "distances")[0] == pytest.approx(expected, rel=1e-9)
        if _out(det, ctx, "contact")[0] == 1.0:
            fired.append(j)
        event(t)
    return phi, fired


def test_a_window_feels_a_small_force_held_for_frames_that_single_frames_miss():
    # per frame the held offset is half of phi: never a contact
    _, fired = _held_offset_run(window=1)
    assert fired == []
    # the mean of the last 8 frames is tested once there are 8: at the 8th frame of the offset its distance
    # is sqrt(8) 0.5 phi = 1.41 phi, and the 9th, the second in a row, confirms the contact
    _, fired = _held_offset_run(window=8)
    assert fired == list(range(9, 21))
    # a quarter of phi: sqrt(8) 0.25 = 0.71 < 1 even with the window full
    assert _held_offset_run(window=8, fraction=0.25)[1] == []
    with pytest.raises(ScenexError, match="window"):
        ContactDetector({"a": 2}, window=0)


def test_the_window_adds_no_false_contacts_on_noise():
    det = ContactDetector({"a": 7}, period=0.005, n_calibration=50, min_consecutive=2, window=8)
    ctx = det.CreateDefaultContext()
    rng = np.random.default_rng(7)
    event = _calibrate(det, ctx, rng.normal(0.0, 0.05, (50, 7)), period=0.005)
    contacts, largest = 0, 0.0
    for j in range(1, 2001):
        t = 0.25 + 0.005 * j
        ctx.SetTime(t)
        det.GetInputPort("a_pressure").FixValue(ctx, rng.normal(0.0, 0.05, 7))
        contacts += int(_out(det, ctx, "contact")[0])
        largest = max(largest, float(_out(det, ctx, "distances")[0]))
        event(t)
    phi = float(_out(det, ctx, "thresholds")[0])
    assert contacts == 0 and largest < phi
