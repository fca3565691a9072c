"""``scenex sweep`` and the backend dispatch: seeds, overrides, results files, resume,
failed runs, Ctrl-C, Ray against local processes; the run controls (Meshcat
buttons, progress estimate).

The machinery tests use a light task function instead of the Drake loop; the
slow test runs the real closed loop on a 5 x 5 cell patch (2 seeds, budget 3).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from scenex_drake.cli import main
from scenex_drake.errors import ScenexError
from scenex_drake.sim import sweep
from scenex_drake.sim.run_controls import (
    PAUSE_BUTTON,
    RATE_SLIDER,
    STOP_BUTTON,
    MeshcatControls,
    cells_left,
    expected_total,
)
from scenex_drake.sim.sweep import (
    SweepSpec,
    load_task_scenario,
    parse_seeds,
    run_sweep,
)

SCENE = Path(__file__).parent / "data" / "small_random_sweep.yaml"
TIME_KEYS = ("wall_time_s", "real_time_factor")


# ------------------------------------------------------------------ light task functions (run in workers)
def fake_task(task):
    """A run whose numbers follow from (seed, strategy); seed 1 fails."""
    rec = {"seed": task.seed, "strategy": task.strategy, "status": "ok", "error": None,
           **{k: None for k in sweep.RUN_KEYS}}
    if task.seed == 1:
        rec.update(status="failed", error="random_objects: could not place object 0")
        return {"record": rec, "curve": None, "metrics": None}
    bonus = 0.1 if task.strategy == "u3" else 0.0
    n = 2 + task.seed
    metrics = {"vision_og_auc": 0.5, "vision_known_fraction": 0.25,
               "final": {"og_auc": 0.6 + 0.05 * task.seed + bonus, "gp_auc": 0.7, "measurements": n,
                         "contacts": 1, "blocked": 0},
               "object_displacement_m": {"a": 0.001, "b": 0.003}, "sim_time_s": 4.0, "wall_time_s": 8.0,
               "real_time_factor": 0.5,
               "measurements": [{"index": i + 1, "og_auc": 0.5 + 0.1 * (i + 1) / n, "gp_auc": 0.7}
                                for i in range(n)]}
    rec.update(sweep.record_from_metrics(metrics))
    return {"record": rec, "curve": sweep.curve_from_metrics(metrics), "metrics": metrics}


def failing_task(task):
    rec = {"seed": task.seed, "strategy": task.strategy, "status": "failed", "error": "boom",
           **{k: None for k in sweep.RUN_KEYS}}
    return {"record": rec, "curve": None, "metrics": None}


# ------------------------------------------------------------------ arguments
def test_parse_seeds_ranges_and_lists():
    assert parse_seeds("0-3,7,2") == [0, 1, 2, 3, 7]
    assert parse_seeds("5") == [5]
    for bad in ("3-1", "a", "", "1,,2", "-2"):
        with pytest.raises(ScenexError, match="--seeds"):
            parse_seeds(bad)


def test_task_scenario_takes_the_seed_and_the_overrides():
    text = SCENE.read_text()
    a = load_task_scenario(text, 3, ["exploration.delta=0.5"], "s.yaml")
    b = load_task_scenario(text, 4, (), "s.yaml")
    assert a.random_objects.seed == 3 and b.random_objects.seed == 4
    assert a.exploration.delta == 0.5 and b.exploration.delta == 0.9
    # another seed, another hidden object
    pa, pb = a.all_objects()[-1].position, b.all_objects()[-1].position
    assert not np.allclose(pa, pb)
    with pytest.raises(ScenexError, match=r"s.yaml: .*--set exploration.nope=1.*exploration.nope"):
        load_task_scenario(text, 0, ["exploration.nope=1"], "s.yaml")
    no_random = text[:text.index("random_objects:")] + text[text.index("head:"):]
    with pytest.raises(ScenexError, match="needs a random_objects section"):
        load_task_scenario(no_random, 0, (), "s.yaml")


def test_record_from_metrics_leaves_keys_of_later_issues_null():
    rec = sweep.record_from_metrics({"vision_og_auc": 0.61, "final": {"og_auc": 0.8, "gp_auc": 0.9,
                                                                      "measurements": 12, "contacts": 3,
                                                                      "blocked": 1},
                                     "object_displacement_m": {"a": 0.002, "b": 0.004},
                                     "sim_time_s": 30.0, "wall_time_s": 60.0, "real_time_factor": 0.5})
    assert rec["final_og_auc_now"] is None and rec["vision_known_fraction"] is None
    assert (rec["final_og_auc"], rec["final_gp_auc"], rec["measurements"], rec["contacts"], rec["blocked"]) == \
        (0.8, 0.9, 12, 3, 1)
    assert rec["max_displacement_m"] == 0.004 and rec["real_time_factor"] == 0.5
    assert sweep.record_from_metrics({"final_og_auc_now": 0.7, "final": {}})["final_og_auc_now"] == 0.7


# ------------------------------------------------------------------ the sweep machinery
def _spec(out, **kw):
    return SweepSpec(scenario=str(SCENE), seeds=[0, 1, 2], strategies=("stc", "u3"), budget=3, out=str(out),
                     **kw)


def test_sweep_writes_results_csv_table_plots_and_records_failures(tmp_path):
    res = run_sweep(_spec(tmp_path, workers=2), task_fn=fake_task, progress=False)
    runs = res["runs"]
    assert [(r["seed"], r["strategy"]) for r in runs] == [(s, st) for s in (0, 1, 2) for st in ("stc", "u3")]
    failed = [r for r in runs if r["status"] == "failed"]
    assert [(r["seed"], r["error"]) for r in failed] == [(1, "random_objects: could not place object 0")] * 2
    stc = res["summary"]["stc"]
    assert (stc["n_ok"], stc["n_failed"]) == (2, 1)
    assert stc["final_og_auc"]["mean"] == pytest.approx(0.65) and stc["final_og_auc"]["std"] == pytest.approx(0.05)
    assert res["summary"]["u3"]["final_og_auc"]["mean"] == pytest.approx(0.75)
    assert stc["measurements"]["mean"] == pytest.approx(3.0) and stc["max_displacement_m"]["mean"] == 0.003
    assert stc["final_og_auc_now"] == {"mean": None, "std": None, "min": None, "max": None}
    # gains over vision's 0.5: seed 0 +0.1, seed 2 +0.2; the extremes are kept with the means
    assert stc["gain"]["min"] == pytest.approx(0.1) and stc["gain"]["max"] == pytest.approx(0.2)
    assert stc["final_og_auc"]["min"] == pytest.approx(0.6) and stc["max_displacement_m"]["max"] == 0.003
    # the share of vision's error (1 - 0.5) left: seed 0 (1 - 0.6) / 0.5 = 0.8, seed 2 (1 - 0.7) / 0.5 = 0.6
    left = [r["error_left"] for r in runs if r["strategy"] == "stc"]
    assert left[1] is None and left[0] == pytest.approx(0.8) and left[2] == pytest.approx(0.6)
    assert stc["error_left"]["mean"] == pytest.approx(0.7) and stc["error_left_cover"]["mean"] is None
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert on_disk["runs"] == runs and on_disk["config"]["budget"] == 3 and on_disk["config"]["workers"] == 2
    with (tmp_path / "runs.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 and rows[0]["final_og_auc"] == "0.6" and rows[2]["status"] == "failed"
    table = (tmp_path / "summary.md").read_text()
    assert "| stc | 2 | 1 | 0.500 ± 0.000 | 0.650 ± 0.050 |" in table and "seed 1 stc: random_objects" in table
    assert ("- stc: below vision on 0 of 2 runs; smallest gain +0.1000 (seed 0); largest push 3.0 mm (seed 2)."
            in table.splitlines())
    per_seed = (tmp_path / "per_seed.md").read_text().splitlines()
    # seed 0: vision 0.5; stc 0.6 (2 measurements, push 3 mm), u3 0.7; seed 1 failed for both
    assert per_seed[2] == "| 0 | 0.500 | – | 0.600 | 0.700 | – | 2 | 3.0 | 0.700 | 0.700 | – | 2 | 3.0 |"
    assert per_seed[3].startswith("| 1 | – | – | – |")
    assert "- u3 ends above stc on 2 of 2 seeds run by both (final grid AUC)." in per_seed
    assert "- stc ends above u3 on 0 of 2 seeds run by both (final grid AUC)." in per_seed
    for name in ("final_auc.png", "auc_vs_measurements.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    # the parent writes metrics.json when the worker did not (a run on another machine)
    assert json.loads((tmp_path / "runs" / "seed_0002_u3" / "metrics.json").read_text())["final"]["measurements"] == 4


def test_auc_curves_carry_a_finished_run_forward():
    from scenex_drake.sim.sweep_report import auc_curves

    runs = [fake_task(sweep.SweepTask("", "", s, "stc", 3)) for s in (0, 2)]  # 2 and 4 measurements
    x, mean, std, n = auc_curves(runs, ["stc"])["stc"]
    assert n == 2 and list(x) == [0, 1, 2, 3, 4]
    # seed 0 ends at 0.6 after 2 measurements and stays there; seed 2 climbs by 0.025 a measurement
    assert mean == pytest.approx([0.5, (0.55 + 0.525) / 2, (0.6 + 0.55) / 2, (0.6 + 0.575) / 2, 0.6])
    assert std[4] == pytest.approx(0.0)


def test_the_digest_follows_the_resolved_scenario_not_the_seed():
    import dataclasses

    text = SCENE.read_text()
    spec = _spec("unused")
    a, b = load_task_scenario(text, 0, ()), load_task_scenario(text, 7, ())
    assert sweep.sweep_digest(spec, text, a) == sweep.sweep_digest(spec, text, b)   # the seed is the run's own
    # the same YAML under another package default (here: the misplaced-charge probability) is another sweep
    other = dataclasses.replace(a, touch=dataclasses.replace(a.touch, p_misplaced=0.0))
    assert sweep.sweep_digest(spec, text, other) != sweep.sweep_digest(spec, text, a)
    assert sweep.sweep_digest(spec, text, a) != sweep.sweep_digest(spec, text)


def test_resume_keeps_finished_runs_and_reruns_failed_ones(tmp_path):
    run_sweep(_spec(tmp_path), task_fn=fake_task, progress=False)
    # every task would fail now: only seed 1 (failed before) is run again
    res = run_sweep(_spec(tmp_path, resume=True), task_fn=failing_task, progress=False)
    assert [r["status"] for r in res["runs"]] == ["ok", "ok", "failed", "failed", "ok", "ok"]
    assert [r["error"] for r in res["runs"] if r["status"] == "failed"] == ["boom", "boom"]
    assert res["config"]["runs_resumed"] == 4
    # another budget is another configuration: refuse to mix it in
    with pytest.raises(ScenexError, match="other settings"):
        run_sweep(SweepSpec(scenario=str(SCENE), seeds=[0], strategies=("stc",), budget=4, out=str(tmp_path),
                            resume=True), task_fn=fake_task, progress=False)
    # without --resume everything runs again
    res = run_sweep(_spec(tmp_path), task_fn=failing_task, progress=False)
    assert all(r["status"] == "failed" for r in res["runs"])


def test_report_only_rewrites_the_report_from_the_finished_runs_and_runs_nothing(tmp_path):
    first = run_sweep(_spec(tmp_path), task_fn=fake_task, progress=False)
    for name in ("summary.md", "per_seed.md", "runs.csv"):
        (tmp_path / name).unlink()
    # failing_task would fail every run: report_only must not call it
    res = run_sweep(_spec(tmp_path, report_only=True), task_fn=failing_task, progress=False)
    assert [(r["seed"], r["strategy"], r["status"]) for r in res["runs"]] == \
        [(s, st, "ok") for s in (0, 2) for st in ("stc", "u3")]
    assert res["summary"]["u3"]["final_og_auc"] == first["summary"]["u3"]["final_og_auc"]
    assert res["config"]["report_only"] and res["config"]["wall_time_s"] == first["config"]["wall_time_s"]
    for name in ("summary.md", "per_seed.md", "runs.csv"):
        assert (tmp_path / name).is_file()


def test_ctrl_c_keeps_the_finished_runs(tmp_path, monkeypatch):
    from scenex_drake import parallel

    def interrupted(fn, payloads, *args, **kwargs):
        yield fn(next(iter(payloads)))
        raise KeyboardInterrupt

    monkeypatch.setattr(parallel, "run_unordered", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(_spec(tmp_path), task_fn=fake_task, progress=False)
    res = json.loads((tmp_path / "results.json").read_text())
    assert [(r["seed"], r["strategy"], r["status"]) for r in res["runs"]] == [(0, "stc", "ok")]
    assert (tmp_path / "runs" / "seed_0000_stc" / "run.json").is_file()


@pytest.mark.parametrize("args, msg", [
    (["--seeds", "3-1"], "--seeds"),
    (["--strategies", "stc,zz"], "unknown entry 'zz'"),
    (["--set", "exploration.delta"], "KEY=VALUE"),
    (["--workers", "0"], "--workers must be >= 1"),
    (["--ray-address", "auto"], "--ray-address needs --backend ray"),
    (["--budget", "-1"], "--budget must be >= 0"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, args, msg):
    assert main(["sweep", str(SCENE), "--out", str(tmp_path / "o"), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert msg in err[-1] and err[-1].startswith("scenex sweep: error:")


def test_missing_scenario_and_help(tmp_path, capsys):
    assert main(["sweep", str(tmp_path / "nope.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["sweep", "--help"])
    assert exc.value.code == 0 and "--backend" in capsys.readouterr().out


# ------------------------------------------------------------------ backends
def _square(x):
    return x * x


def test_local_pool_and_inline_give_every_result():
    from scenex_drake.parallel import run_unordered

    assert sorted(run_unordered(_square, range(5), workers=2)) == [0, 1, 4, 9, 16]
    assert list(run_unordered(_square, [3, 4], workers=1)) == [9, 16]
    assert sorted(run_unordered(_square, [3, 4], workers=1, fresh_process=True)) == [9, 16]


def _die(x):
    import os
    if x == 2:
        os._exit(3)  # a worker killed outright, as by a crash in native code
    return x


def test_a_dead_local_worker_ends_the_loop_with_one_line_not_a_hang():
    from scenex_drake.parallel import run_unordered

    got = []
    with pytest.raises(ScenexError, match="a worker process died"):
        got.extend(run_unordered(_die, [2, 1, 3], workers=1, fresh_process=True))
    assert 2 not in got


_SLEEPER = """
import os, sys, time
from pathlib import Path
from scenex_drake.parallel import run_unordered

def nap(folder):
    Path(folder, str(os.getpid())).write_text("")
    time.sleep(60)

if __name__ == "__main__":
    for _ in run_unordered(nap, [sys.argv[1]] * 2, workers=2):
        pass
"""


def test_sigterm_to_the_parent_stops_its_workers_too(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "sleeper.py"
    script.write_text(_SLEEPER)
    pids = tmp_path / "pids"
    pids.mkdir()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    proc = subprocess.Popen([sys.executable, str(script), str(pids)], env=env, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 60
        while len(list(pids.iterdir())) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        workers = [int(p.name) for p in pids.iterdir()]
        assert len(workers) == 2
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)

        def alive(pid):
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                return False
            return True

        deadline = time.monotonic() + 10
        while any(alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(alive(p) for p in workers)
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.slow
def test_ray_backend_matches_local_on_the_closed_loop(tmp_path):
    """The same two seeds through Drake: Ray tasks and local processes agree (but for the clock)."""
    pytest.importorskip("ray")
    results = {}
    for backend in ("local", "ray"):
        out = tmp_path / backend
        spec = SweepSpec(scenario=str(SCENE), seeds=[0, 1], strategies=("stc",), budget=3, out=str(out),
                         workers=2, backend=backend)
        results[backend] = run_sweep(spec, progress=False)
    local, ray_ = results["local"]["runs"], results["ray"]["runs"]
    assert [r["status"] for r in local] == ["ok", "ok"], local
    assert sum(r["measurements"] + r["blocked"] for r in local) > 0  # the arm did something

    def numbers(runs):
        return [{k: v for k, v in r.items() if k not in TIME_KEYS} for r in runs]
    assert numbers(local) == numbers(ray_)
    for seed in ("seed_0000_stc", "seed_0001_stc"):
        a = json.loads((tmp_path / "local" / "runs" / seed / "run.json").read_text())["curve"]
        b = json.loads((tmp_path / "ray" / "runs" / seed / "run.json").read_text())["curve"]
        assert a == b
    import ray
    assert not ray.is_initialized()  # the sweep's own Ray is shut down


@pytest.mark.slow
def test_private_ray_twice_in_one_process_and_env_restored():
    """Each call starts and stops its own Ray (with its auth token) and leaves the environment as it was."""
    pytest.importorskip("ray")
    import os

    import ray

    from scenex_drake.parallel import run_unordered

    before = {k: os.environ.get(k) for k in ("RAY_AUTH_MODE", "RAY_AUTH_TOKEN")}
    for _ in range(2):
        got = sorted(map(tuple, run_unordered(parse_seeds, ["0-2", "5"], workers=1, backend="ray")))
        assert got == [(0, 1, 2), (5,)]
        assert not ray.is_initialized()
        assert {k: os.environ.get(k) for k in before} == before


@pytest.mark.slow
def test_benchmark_ray_backend_matches_local(tmp_path):
    pytest.importorskip("ray")
    args = ["benchmark", "--scenes", "2", "--budget", "30", "--record-every", "10", "--strategies", "stc,u3",
            "--workers", "2"]
    assert main([*args, "--out", str(tmp_path / "local")]) == 0
    assert main([*args, "--out", str(tmp_path / "ray"), "--backend", "ray"]) == 0
    a = json.loads((tmp_path / "local" / "results.json").read_text())
    b = json.loads((tmp_path / "ray" / "results.json").read_text())
    assert a["camera_only"] == b["camera_only"] and a["kernels"] == b["kernels"]
    for strategy in ("stc", "u3"):
        sa, sb = a["strategies"][strategy], b["strategies"][strategy]
        sa.pop("predict_plan_s_per_measurement")  # a clock, not a result
        sb.pop("predict_plan_s_per_measurement")
        assert sa == sb
    assert b["config"]["run"]["backend"] == "ray"


# ------------------------------------------------------------------ run controls
class _FakeMeshcat:
    """Buttons whose click counts follow a script, one entry per poll round."""

    def __init__(self, pause=(), stop=(), rate=()):
        self.script = {PAUSE_BUTTON: list(pause), STOP_BUTTON: list(stop)}
        self.rates = list(rate)
        self.added, self.deleted = [], []

    def AddButton(self, name, keycode=""):
        self.added.append(name)

    def AddSlider(self, name, lo, hi, step, value, *a):
        self.added.append(name)
        self.rate = value

    def GetButtonClicks(self, name):
        s = self.script[name]
        return s.pop(0) if len(s) > 1 else (s[0] if s else 0)

    def GetSliderValue(self, name):
        return self.rates.pop(0) if len(self.rates) > 1 else (self.rates[0] if self.rates else self.rate)

    def DeleteButton(self, name, strict=True):
        self.deleted.append(name)

    def DeleteSlider(self, name, strict=True):
        self.deleted.append(name)


class _FakeSimulator:
    def __init__(self):
        self.rates, self.resets = [], 0

    def set_target_realtime_rate(self, rate):
        self.rates.append(rate)

    def ResetStatistics(self):
        self.resets += 1


def test_pause_blocks_until_resume_and_stop_ends_the_run(monkeypatch):
    import scenex_drake.sim.run_controls as rc

    sleeps = []
    monkeypatch.setattr(rc.time, "sleep", sleeps.append)
    # poll 1: nothing; poll 2: pause clicked, then two rounds paused, then resume clicked
    mc = _FakeMeshcat(pause=[0, 1, 1, 1, 2], stop=[0])
    sim = _FakeSimulator()
    ctl = MeshcatControls(mc, sim)
    assert set(mc.added) == {PAUSE_BUTTON, STOP_BUTTON, RATE_SLIDER} and sim.rates == [0.0]
    assert ctl.poll(force=True) is False and not ctl.paused
    assert ctl.poll(force=True) is False and not ctl.paused
    assert len(sleeps) == 3 and sim.resets == 1  # paused for three rounds; pacing restarts at resume
    mc.script[STOP_BUTTON] = [1]
    assert ctl.poll(force=True) is True and ctl.stopped
    ctl.close()
    assert set(mc.deleted) == set(mc.added)


def test_rate_slider_sets_the_simulator_rate():
    mc = _FakeMeshcat(rate=[0.0, 1.5])
    sim = _FakeSimulator()
    ctl = MeshcatControls(mc, sim, rate=0.0)
    ctl.poll(force=True)
    ctl.poll(force=True)
    assert sim.rates == [0.0, 1.5]


def test_controls_on_a_real_meshcat():
    from pydrake.geometry import Meshcat, MeshcatParams

    meshcat = Meshcat(MeshcatParams(host="localhost"))
    try:
        sim = _FakeSimulator()
        ctl = MeshcatControls(meshcat, sim, rate=1.0)
        assert meshcat.GetButtonClicks(PAUSE_BUTTON) == 0 and meshcat.GetSliderValue(RATE_SLIDER) == 1.0
        meshcat.SetSliderValue(RATE_SLIDER, 2.0)
        assert ctl.poll(force=True) is False and sim.rates == [1.0, 2.0]
        ctl.close()
        with pytest.raises(RuntimeError):
            meshcat.GetButtonClicks(STOP_BUTTON)
    finally:
        del meshcat


def test_progress_total_follows_the_reachable_unknown_cells():
    known = np.zeros((5, 5), bool)
    known[0, :] = True                    # 5 seen
    unreachable = np.zeros((5, 5), bool)
    unreachable[4, :] = True              # 5 out of reach
    unreachable[0, 0] = True              # overlaps a known cell
    assert cells_left(known, unreachable) == 15
    assert expected_total(measured=4, left=15, budget=300) == 19
    assert expected_total(measured=4, left=15, budget=10) == 10


@pytest.mark.slow
def test_stop_button_ends_the_touch_phase_with_results_written(tmp_path, monkeypatch):
    """The real loop with the controls: 'Stop run' after the first measurement ends it early and cleanly."""
    from pydrake.geometry import Meshcat, MeshcatParams

    import scenex_drake.sim.exploration_run as er
    from scenex_drake.sim.scenario import load_scenario

    seen = {"polls": 0, "closed": False}

    class StopAfterFirstMeasurement(MeshcatControls):
        def poll(self, force=False):
            seen["polls"] += 1
            lines = (tmp_path / "measurements.jsonl").read_text().splitlines()
            return len(lines) >= 1

        def close(self):
            seen["closed"] = True
            super().close()

    monkeypatch.setattr(er, "MeshcatControls", StopAfterFirstMeasurement)
    meshcat = Meshcat(MeshcatParams(host="localhost"))
    try:
        m = er.run_exploration(load_scenario(Path(__file__).parent / "data" / "small_closed_loop.yaml"), tmp_path,
                               strategy="stc", budget=14, meshcat=meshcat, record=False, progress=False,
                               controls=True)
    finally:
        del meshcat
    assert seen["closed"] and seen["polls"] > 100
    assert m["final"]["measurements"] == 1 and not m["final"]["done"]
    assert json.loads((tmp_path / "metrics.json").read_text())["final"]["measurements"] == 1
    assert 0.0 <= m["vision_known_fraction"] <= 1.0


@pytest.mark.slow
def test_a_failed_ray_task_ends_the_loop_with_one_line():
    pytest.importorskip("ray")
    from scenex_drake.parallel import run_unordered

    with pytest.raises(ScenexError, match="a Ray task failed"):
        list(run_unordered(parse_seeds, ["0-1", "bad"], workers=1, backend="ray"))


def test_extremes_line_names_the_runs_below_vision_and_the_largest_push():
    from scenex_drake.sim.sweep_report import extremes_line, with_derived

    def rec(seed, vision, final, push, status="ok"):
        return with_derived({"seed": seed, "strategy": "stc", "status": status, "vision_og_auc": vision,
                             "final_og_auc": final, "max_displacement_m": push})

    runs = [rec(0, 0.97, 0.969, 0.004), rec(1, 0.93, 0.96, 0.0108), rec(2, 0.98, 0.972, 0.002),
            rec(3, 0.9, 0.5, 0.5, status="failed"), rec(4, 0.9822382478632479, 0.9822382478632478, 0.001)]
    assert runs[0]["gain"] == pytest.approx(-0.001)
    # seed 4 ends with vision's map to the last bit but one: not below it
    assert extremes_line(runs, "stc") == ("- stc: below vision on 2 of 4 runs (seeds 0, 2); smallest gain -0.0080 "
                                         "(seed 2); largest push 10.8 mm (seed 1).")
    assert extremes_line(runs, "u3") == "- u3: no finished run."
    assert "below vision on 1 of 3 runs (seed 2);" in extremes_line(runs[1:], "stc")
