"""`scenex benchmark`: a tiny run, its files, resume, workers and the bad-input errors."""

import json

import numpy as np
import pytest

from scenex_drake.cli import main

TINY = ["benchmark", "--scenes", "2", "--budget", "30", "--record-every", "10"]


def _numbers(res):
    """The strategies' curves without the timing fields (which vary run to run)."""
    return {name: {k: v for k, v in s.items() if k != "predict_plan_s_per_measurement"}
            for name, s in res["strategies"].items()}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    assert main([*TINY, "--out", str(out)]) == 0
    return out


def test_results_json_keys_values_and_files(tiny_run):
    res = json.loads((tiny_run / "results.json").read_text())
    cam = res["camera_only"]
    assert res["n_scenes"] == 2
    for key in ("og_auc", "gp_auc"):
        assert 0.5 < cam[key]["mean"] < 1.0 and cam[key]["std"] >= 0
    # the GP map beats the plain grid after the camera on these scenes (numbers of seed 0)
    assert cam["gp_auc"]["mean"] > cam["og_auc"]["mean"]
    assert set(res["kernels"]) == {"se", "nn"}
    assert all(0.5 < res["kernels"][k]["auc"] < 1.0 for k in ("se", "nn"))
    assert res["kernels"]["se"]["auc"] == cam["gp_auc"]["mean"]
    assert set(res["strategies"]) == {"stc", "u1", "u2", "u3", "random", "ig"}
    for s in res["strategies"].values():
        assert s["measurements"] == [0, 10, 20, 30]
        for key in ("og_auc_mean", "og_auc_var", "gp_auc_mean", "gp_auc_var"):
            assert len(s[key]) == 4 and all(np.isfinite(s[key]))
        # every curve starts from the camera map
        assert s["og_auc_mean"][0] == pytest.approx(cam["og_auc"]["mean"], abs=1e-12)
        # ... and from the same exploration GP (fewer training cells than the camera-only one)
        assert s["gp_auc_mean"][0] == res["strategies"]["stc"]["gp_auc_mean"][0]
        assert cam["og_auc"]["mean"] < s["gp_auc_mean"][0] <= cam["gp_auc"]["mean"] + 0.02
        assert s["og_auc_mean"][-1] > s["og_auc_mean"][0]
        assert s["n_measurements_mean"] == 30
        for key in ("measurements_to_gp_auc", "measurements_to_og_auc"):
            assert set(s[key]) == {"0.90", "0.95", "0.97"}
            for c in s[key].values():
                got = [x for x in c["per_scene"] if x is not None]
                assert len(c["per_scene"]) == 2 and c["count"] == len(got)
                assert all(x in (0, 10, 20, 30) for x in got)
    cfg = res["config"]
    assert cfg["exploration"]["budget"] == 30 and cfg["n_scenes"] == 2 and cfg["seed"] == 0
    assert cfg["camera_gp_configs"]["nn"]["kernel"] == "nn" and cfg["camera_gp_configs"]["se"]["n_train"] == 5000
    assert cfg["exploration_gp_config"]["n_train"] == 1000 and cfg["planner_configs"]["u3"]["delta"] > 0
    assert cfg["run"]["workers"] == 1
    for name in ("fig5a_utility_og.png", "fig5b_utility_gp.png", "fig5c_stc_vs_u3.png", "fig6_kernels_roc.png",
                 "touches_to_gp_auc.png"):
        assert (tiny_run / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    curves = (tiny_run / "curves.csv").read_text().splitlines()
    assert curves[0].startswith("strategy,measurements") and len(curves) == 1 + 6 * 4
    table = (tiny_run / "results.md").read_text()
    assert "0.7697" in table and "0.9058" in table and f"{cam['og_auc']['mean']:.4f}" in table


def test_resume_skips_finished_scenes_and_gives_the_same_numbers(tiny_run, capsys):
    first = json.loads((tiny_run / "results.json").read_text())
    keep = tiny_run / "scenes" / "scene_0000.json"
    mtime = keep.stat().st_mtime_ns
    (tiny_run / "scenes" / "scene_0001.json").unlink()
    capsys.readouterr()
    assert main([*TINY, "--out", str(tiny_run), "--resume"]) == 0
    assert "(1 already done)" in capsys.readouterr().err
    assert keep.stat().st_mtime_ns == mtime
    again = json.loads((tiny_run / "results.json").read_text())
    assert _numbers(again) == _numbers(first)
    assert again["camera_only"] == first["camera_only"]
    # another budget is another configuration: refuse to mix it in
    assert main(["benchmark", "--scenes", "2", "--budget", "20", "--out", str(tiny_run), "--resume"]) == 2
    assert "different settings" in capsys.readouterr().err


def test_user_maps_with_two_workers_match_one_worker(tmp_path):
    maps = tmp_path / "maps"
    maps.mkdir()
    a = np.zeros((14, 22), dtype=bool)
    a[4:9, 10:15] = True
    np.save(maps / "a.npy", a)
    b = np.zeros((18, 12), dtype=bool)
    b[10:14, 3:6] = True
    b[2:4, 8:11] = True
    np.save(maps / "b.npy", b)
    args = ["benchmark", "--maps", str(maps), "--strategies", "stc,u3", "--kernels", "se",
            "--budget", "40", "--record-every", "20"]
    assert main([*args, "--out", str(tmp_path / "w1")]) == 0
    assert main([*args, "--out", str(tmp_path / "w2"), "--workers", "2"]) == 0
    r1 = json.loads((tmp_path / "w1" / "results.json").read_text())
    r2 = json.loads((tmp_path / "w2" / "results.json").read_text())
    assert r1["n_scenes"] == 2 and set(r1["strategies"]) == {"stc", "u3"}
    assert _numbers(r1) == _numbers(r2) and r1["camera_only"] == r2["camera_only"]
    names = sorted(json.loads(p.read_text())["name"] for p in (tmp_path / "w1" / "scenes").glob("*.json"))
    assert names == ["a.npy", "b.npy"]


@pytest.mark.parametrize("case", ["missing", "empty", "unreadable", "no_free", "strategy", "kernel"])
def test_bad_input_exit_code_2_and_one_line(tmp_path, capsys, case):
    maps = tmp_path / "maps"
    args = ["benchmark", "--out", str(tmp_path / "out"), "--maps", str(maps)]
    if case != "missing":
        maps.mkdir()
    if case == "unreadable":
        (maps / "broken.npy").write_bytes(b"\x00garbage")
    if case == "no_free":
        np.save(maps / "full.npy", np.ones((5, 5), bool))
    if case in ("strategy", "kernel"):
        np.save(maps / "ok.npy", np.eye(5, dtype=bool))
        args += ["--strategies", "stc,u9"] if case == "strategy" else ["--kernels", "rbf"]
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("scenex benchmark: error:")
    expected = {"missing": "does not exist", "empty": "no .png or .npy", "unreadable": "broken.npy",
                "no_free": "no free cell", "strategy": "'u9'", "kernel": "'rbf'"}[case]
    assert expected in err
    assert not (tmp_path / "out" / "results.json").exists()


def test_default_budget_and_cadence_follow_the_largest_map(tmp_path):
    import argparse

    from scenex_drake.bench import cli

    np.save(tmp_path / "small.npy", np.eye(10, 20, dtype=bool))
    np.save(tmp_path / "large.npy", np.eye(30, 40, dtype=bool))
    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    config, jobs = cli.build_config(parser.parse_args(["--maps", str(tmp_path)]))
    assert [name for _, _, name in jobs] == ["large.npy", "small.npy"]
    assert config.exploration.budget == 1440  # ceil(1.2 * 30 * 40)
    assert config.exploration.record_every == 20  # ceil(1440 / 50) = 29, capped at RECORD_EVERY_MAX
    config, jobs = cli.build_config(parser.parse_args(["--scenes", "3", "--strategies", "u3,stc,u3"]))
    assert len(jobs) == 3 and config.strategies == ("u3", "stc")
    assert config.exploration.budget == 5880 and config.n_scenes == 3
