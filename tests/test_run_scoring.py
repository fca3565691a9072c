"""Scoring finished runs again: the truths of a run folder, and the misplaced-charge calibration script."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from scenex_drake.sim.vision import run_folder_truths

ROOT = Path(__file__).resolve().parents[1]
RANDOM = ROOT / "diagrams" / "tabletop_random.yaml"


def test_a_sweep_folder_gives_its_seed_and_both_truths(tmp_path):
    sc, centre, cover = run_folder_truths(RANDOM, tmp_path / "seed_0003_stc")
    assert sc.random_objects.seed == 3
    assert centre.shape == cover.shape == sc.grid.coarse_spec().shape
    assert centre.sum() > 0 and not (centre & ~cover).any() and cover.sum() > centre.sum()
    other, centre4, _ = run_folder_truths(RANDOM, tmp_path / "seed_0004_stc")
    assert other.random_objects.seed == 4 and (centre4 != centre).any()


def test_the_calibration_script_counts_contacts_on_cells_whose_centre_is_free(tmp_path):
    folder = tmp_path / "seed_0003_stc"
    folder.mkdir()
    _, centre, cover = run_folder_truths(RANDOM, folder)
    occ = np.argwhere(centre)[0]
    rim = np.argwhere(cover & ~centre)[0]          # an object reaches in, its centre is free
    free = np.argwhere(~cover)[0]
    lo = np.zeros(centre.shape)
    known = np.zeros(centre.shape, bool)
    known[tuple(free)] = True
    lo[tuple(free)] = -6.9                          # vision saw it empty
    np.savez(folder / "grids.npz", vision_coarse_logodds=lo, vision_coarse_known=known)
    lines = [{"cell": [int(v) for v in c], "contact": hit}
             for c, hit in ((occ, True), (rim, True), (free, True), (occ, False))]
    (folder / "measurements.jsonl").write_text("\n".join(json.dumps(m) for m in lines) + "\n")
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "calibrate_contact_charge.py"), str(RANDOM),
                          str(folder)], capture_output=True, text=True, check=True).stdout
    assert "1 runs, 3 contacts" in out
    # two of the three contacts are on cells whose centre is free: the rim cell and the empty one
    assert "2 of 3 = 0.667 (touch.p_misplaced)" in out
    assert "unknown              2            1        2" in out   # the occupied and the rim cell
    assert "empty                1            0        0" in out
