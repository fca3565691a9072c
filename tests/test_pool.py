"""Pooling benchmark folders (bench/pool.py and scripts/pool_benchmarks.py) on hand-made scene files."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scenex_drake.bench.pool import compare, fewer_touches, load_scene_curves, markdown
from scenex_drake.errors import ScenexError

ROOT = Path(__file__).resolve().parents[1]
M = [0, 100, 200, 300, 400]


def _write(folder: Path, curves: list[dict], measurements=M):
    (folder / "scenes").mkdir(parents=True)
    for i, c in enumerate(curves):
        runs = {s: {"measurements": list(measurements), "gp_auc": list(v), "og_auc": list(v)} for s, v in c.items()}
        (folder / "scenes" / f"scene_{i:04d}.json").write_text(json.dumps({"index": i, "strategies": runs}))


def _two_folders(tmp_path):
    # reference crosses 0.95 at 300 in both folders (linear 0.80 -> 0.98 by 0.05 per 100);
    # 'fast' reaches it at 200 in folder a and at 250 in folder b
    ref = [0.80, 0.85, 0.90, 0.95, 0.98]
    _write(tmp_path / "a", [{"u3": ref, "fast": [0.80, 0.875, 0.95, 0.97, 0.98]}] * 2)
    _write(tmp_path / "b", [{"u3": ref, "fast": [0.80, 0.85, 0.925, 0.975, 0.98]}] * 2)
    return [tmp_path / "a", tmp_path / "b"]


def test_pooled_crossing_per_folder_spread_and_paired_scenes(tmp_path):
    pc = load_scene_curves(_two_folders(tmp_path), ["u3", "fast"])
    assert pc.curves["fast"].shape == (4, 5) and list(pc.folder) == [0, 0, 1, 1]
    r = compare(pc, "fast", "u3", thresholds=(0.95,))
    c = r["crossing"]["0.95"]
    # pooled mean curve of 'fast': 0.80, 0.8625, 0.9375, 0.9725, 0.98 -> crosses 0.95 at 200 + 100 * 0.0125 / 0.035
    assert c["reference"] == pytest.approx(300.0)
    assert c["strategy"] == pytest.approx(200 + 100 * 0.0125 / 0.035)
    assert c["fewer_pct"] == pytest.approx(100 * (1 - c["strategy"] / 300))
    # folder a: 200 vs 300 -> 33.3 %; folder b: 250 vs 300 -> 16.7 %
    assert c["per_folder_fewer_pct"] == pytest.approx([100 / 3, 50 / 3])
    assert c["folder_mean"] == pytest.approx(25.0)
    assert c["folder_se"] == pytest.approx(np.std([100 / 3, 50 / 3], ddof=1) / np.sqrt(2))
    assert r["scenes_ahead"] == 4 and r["n_scenes"] == 4 and r["n_folders"] == 2
    # per-scene mean over the checkpoints: a (0 + .025 + .05 + .02 + 0) / 5 = .019, b .05 / 5 = .01
    assert r["mean_auc_diff"] == pytest.approx(0.0145)
    assert r["worst_lag_se"] == 0.0  # never behind
    text = markdown(pc, {"fast": r}, "u3")
    assert "4 scenes from 2 folders" in text and "+33.3" in text and "+16.7" in text


def test_a_strategy_behind_at_one_checkpoint_shows_its_lag_in_standard_errors(tmp_path):
    ref = [0.80, 0.85, 0.90, 0.95, 0.98]
    lag = [[0.80, 0.83, 0.95, 0.97, 0.98], [0.80, 0.84, 0.95, 0.97, 0.98]]  # behind at 100 by 0.02 and 0.01
    _write(tmp_path / "a", [{"u3": ref, "s": lag[0]}, {"u3": ref, "s": lag[1]}])
    r = compare(load_scene_curves([tmp_path / "a"], ["u3", "s"]), "s", "u3", thresholds=(0.90,))
    d = np.array([-0.02, -0.01])
    assert r["worst_lag_at"] == 100
    assert r["worst_lag_se"] == pytest.approx(-d.mean() / (d.std(ddof=1) / np.sqrt(2)))


def test_never_reached_is_none_and_fewer_touches_handles_it():
    assert fewer_touches(None, 300) is None and fewer_touches(200, None) is None
    assert fewer_touches(330, 300) == pytest.approx(-10.0)


def test_bad_folders_are_named(tmp_path):
    with pytest.raises(ScenexError, match="not a `scenex benchmark` output folder"):
        load_scene_curves([tmp_path], ["u3"])
    _write(tmp_path / "a", [{"u3": [0.8] * 5, "ig": [0.8] * 5}])
    _write(tmp_path / "b", [{"u3": [0.8] * 3, "ig": [0.8] * 3}], measurements=[0, 200, 400])
    with pytest.raises(ScenexError, match="other checkpoints"):
        load_scene_curves([tmp_path / "a", tmp_path / "b"], ["u3", "ig"])
    with pytest.raises(ScenexError, match="has all of u3, stc"):
        load_scene_curves([tmp_path / "a"], ["u3", "stc"])
    (tmp_path / "c" / "scenes").mkdir(parents=True)
    (tmp_path / "c" / "scenes" / "scene_0000.json").write_text("{not json")
    with pytest.raises(ScenexError, match="scene_0000.json: not a benchmark scene file"):
        load_scene_curves([tmp_path / "c"], ["u3"])


def test_script_reports_and_exits_2_on_bad_input(tmp_path):
    folders = [str(f) for f in _two_folders(tmp_path)]
    out = tmp_path / "pooled.md"
    ok = subprocess.run([sys.executable, str(ROOT / "scripts" / "pool_benchmarks.py"), *folders,
                         "--strategies", "fast", "--reference", "u3", "--out", str(out),
                         "--plot", str(tmp_path / "pooled.png")],
                        capture_output=True, text=True, check=False)
    assert ok.returncode == 0, ok.stderr
    assert "+33.3" in out.read_text() and "never behind" in out.read_text()
    assert (tmp_path / "pooled.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads(out.with_suffix(".json").read_text())["results"]["fast"]["scenes_ahead"] == 4
    bad = subprocess.run([sys.executable, str(ROOT / "scripts" / "pool_benchmarks.py"), str(tmp_path)],
                         capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "error:" in bad.stderr and "Traceback" not in bad.stderr
