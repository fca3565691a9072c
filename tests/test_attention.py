"""Attention and whole-table evidence on hard rendered scenes of the real station (issue 11)."""

import math

import numpy as np
import pytest

from scenex_drake.core.metrics import auc
from scenex_drake.sim.scenario import load_scenario
from scenex_drake.sim.vision import object_footprints, run_vision
from scenex_drake.vision.attention import AttentionParams, find_candidates, fit_plane_ransac

# A 25 cm box with a low box hidden behind it (the head looks from +x), a thin 3 cm
# cylinder, a flat 3 cm box, an ellipsoid, and an object excluded from vision.
HARD = """
name: hard_table
table: {length: 0.8, width: 0.9, height: 0.75, center: [0.55, 0.0]}
objects:
  - {name: tall_box, shape: box, size: [0.06, 0.06, 0.25], position: [0.63, 0.04], color: [0.8, 0.2, 0.2, 1]}
  - {name: low_box, shape: box, size: [0.05, 0.04, 0.04], position: [0.52, 0.04], color: [0.9, 0.8, 0.1, 1]}
  - {name: thin_cylinder, shape: cylinder, size: [0.015, 0.10], position: [0.55, -0.16], color: [0.2, 0.6, 0.9, 1]}
  - {name: flat_box, shape: box, size: [0.08, 0.06, 0.03], position: [0.70, -0.13], yaw: 0.4,
     color: [0.3, 0.7, 0.3, 1]}
  - {name: egg, shape: ellipsoid, size: [0.04, 0.03, 0.035], position: [0.69, 0.19], color: [0.8, 0.4, 0.9, 1]}
  - {name: ghost, shape: cylinder, size: [0.03, 0.08], position: [0.52, 0.20], color: [0.2, 0.3, 0.85, 1],
     visible: false}
head: {base_position: [1.3, 0.0, 1.3], base_yaw: 3.141592653589793, max_fixations: 5}
grid: {origin: [-0.10, -0.27], extent: [0.30, 0.54], coarse_cell: 0.03, fine_factor: 3}
"""


@pytest.fixture(scope="module")
def hard():
    scenario = load_scenario(HARD)
    assert scenario.head.fixations == []  # absent: attention
    run = run_vision(scenario, progress=False)
    fp = object_footprints(scenario, run.fine.spec, run.station.object_configs)
    return scenario, run, fp


def _dist_to_candidate(run, obj):
    d = [math.hypot(c.p_W[0] - obj.position[0], c.p_W[1] - obj.position[1]) for c in run.candidates]
    return min(d) if d else float("inf")


def test_attention_finds_every_visible_object_within_2_cm(hard):
    scenario, run, _ = hard
    for c in run.candidates:
        print(f"candidate at ({c.p_W[0]:.3f}, {c.p_W[1]:.3f}), area {c.area * 1e4:.0f} cm2, height {c.height:.3f} m")
    by_name = {o.name: o for o in run.station.object_configs}
    for name in ("tall_box", "flat_box", "egg", "thin_cylinder"):
        d = _dist_to_candidate(run, by_name[name])
        print(f"{name}: nearest candidate {100 * d:.1f} cm")
        assert d <= 0.02, name
    # the excluded object and the one in the tall box's shadow are never candidates
    assert _dist_to_candidate(run, by_name["ghost"]) > 0.05
    assert _dist_to_candidate(run, by_name["low_box"]) > 0.05
    assert len(run.candidates) == 4 and len(run.fixations) == 4 and run.objects_found == 4
    # the largest footprint first
    assert [c.area for c in run.candidates] == sorted((c.area for c in run.candidates), reverse=True)


def test_tall_box_segmented_and_its_shadow_stays_unknown(hard):
    scenario, run, fp = hard
    prob, known = run.fine.prob(), run.fine.observed
    tall = fp["tall_box"]
    print(f"tall box: {tall.sum()} cells, {(known & (prob > 0.5))[tall].sum()} occupied")
    assert (known & (prob > 0.5))[tall].mean() >= 0.6
    assert not known[fp["low_box"]].any()
    # the strip 4-15 cm behind the tall box's back face (towards -x), across its width
    xy = run.fine.spec.cell_centers().reshape(*run.fine.spec.shape, 2)
    xy_W = scenario.to_world(xy.reshape(-1, 2)).reshape(xy.shape)
    strip = (xy_W[..., 0] < 0.63 - 0.03 - 0.04) & (xy_W[..., 0] > 0.63 - 0.03 - 0.15) & \
        (np.abs(xy_W[..., 1] - 0.04) < 0.02)
    assert strip.sum() > 20 and not known[strip].any()
    # while the table in front of it (towards the head) is seen empty
    front = (xy_W[..., 0] > 0.63 + 0.03 + 0.02) & (np.abs(xy_W[..., 1] - 0.04) < 0.02)
    assert known[front].mean() > 0.9 and prob[front].max() < 0.5


def test_excluded_object_stays_unknown_though_the_views_cover_the_table(hard):
    scenario, run, fp = hard
    known = run.fine.observed
    assert fp["ghost"].sum() > 20 and not known[fp["ghost"]].any()
    # the wide look covers the whole grid: everything but shadows and the hidden object is known
    print(f"fine grid known {known.mean():.3f}; planning grid known {run.coarse.observed.mean():.3f}")
    assert known.mean() > 0.6
    spec = scenario.grid.coarse_spec()
    truth = np.zeros(spec.shape, bool)
    for m in object_footprints(scenario, spec, run.station.object_configs).values():
        truth |= m
    a = auc(run.coarse.prob().ravel(), truth.ravel())
    print(f"planning-grid AUC after vision {a:.3f}")
    assert a >= 0.85


def test_table_plane_ransac_ignores_a_box_top():
    rng = np.random.default_rng(4)
    table = np.column_stack([rng.uniform(0, 1, 3000), rng.uniform(0, 1, 3000), rng.normal(0.75, 0.001, 3000)])
    top = np.column_stack([rng.uniform(0.2, 0.5, 1500), rng.uniform(0.2, 0.5, 1500), np.full(1500, 0.85)])
    n, d, inl = fit_plane_ransac(np.vstack([table, top]), seed=0)
    assert abs(n[2]) > 0.999 and abs(d - 0.75) < 0.002 and inl[:3000].mean() > 0.95 and not inl[3000:].any()


def test_candidates_of_a_synthetic_cloud_are_ranked_by_footprint():
    rng = np.random.default_rng(5)
    table = np.column_stack([rng.uniform(-0.3, 0.3, 20000), rng.uniform(-0.3, 0.3, 20000), np.zeros(20000)])

    def box(cx, cy, sx, sy, h, n=3000):
        return np.column_stack([rng.uniform(cx - sx / 2, cx + sx / 2, n), rng.uniform(cy - sy / 2, cy + sy / 2, n),
                                rng.uniform(0.0, h, n)])
    hand = box(0.15, -0.15, 0.05, 0.05, 0.05) + [0, 0, 0.10]  # held 10 cm over the table: not an object
    cloud = np.vstack([table, box(0.1, 0.1, 0.08, 0.06, 0.1), box(-0.1, -0.1, 0.04, 0.04, 0.03),
                       box(0.15, -0.15, 0.05, 0.05, 0.05), hand])
    cands = find_candidates(cloud, np.eye(4), (-0.3, -0.3, 0.3, 0.3), AttentionParams())
    centres = [np.round(c.center_T, 2).tolist() for c in cands]
    print(centres, [round(c.height, 3) for c in cands])
    assert len(cands) == 3
    assert np.allclose(cands[0].center_T, [0.1, 0.1], atol=0.01) and np.isclose(cands[0].height, 0.1, atol=0.005)
    assert np.allclose(cands[1].center_T, [0.15, -0.15], atol=0.01) and cands[1].height < 0.06
    assert np.allclose(cands[2].center_T, [-0.1, -0.1], atol=0.01)


def test_touching_footprints_split_at_their_neck():
    from scenex_drake.vision.attention import split_footprint

    mask = np.zeros((12, 20), bool)
    mask[2:10, 1:8] = True      # a 7 x 8 cell object
    mask[3:9, 11:17] = True     # a 6 x 6 one, 3 cells away
    mask[5:7, 8:11] = True      # joined by a 2-cell neck (stereo bleed)
    rr, cc = np.nonzero(mask)
    parts = split_footprint(rr, cc)
    assert len(parts) == 2
    sizes = sorted(int(p.sum()) for p in parts)
    assert abs(sizes[0] - 36) <= 4 and abs(sizes[1] - 56) <= 4
    rect = np.zeros((8, 16), bool)
    rect[1:7, 1:15] = True      # one long box: no neck, one part
    assert len(split_footprint(*np.nonzero(rect))) == 1


CLUTTER = """
name: clutter
objects:
  - {name: a, shape: box, size: [0.05, 0.05, 0.12], position: [0.55, 0.00], color: [0.8, 0.2, 0.2, 1]}
  - {name: b, shape: cylinder, size: [0.025, 0.09], position: [0.55, 0.075], color: [0.2, 0.7, 0.2, 1]}
  - {name: c, shape: ellipsoid, size: [0.03, 0.025, 0.03], position: [0.63, 0.04], color: [0.8, 0.6, 0.1, 1]}
  - {name: d, shape: box, size: [0.07, 0.04, 0.05], position: [0.64, -0.07], yaw: 0.7, color: [0.6, 0.2, 0.8, 1]}
  - {name: e, shape: cylinder, size: [0.02, 0.06], position: [0.50, -0.10], color: [0.1, 0.6, 0.8, 1]}
  - {name: f, shape: box, size: [0.04, 0.04, 0.20], position: [0.70, 0.17], color: [0.9, 0.5, 0.5, 1]}
  - {name: g, shape: cylinder, size: [0.02, 0.05], position: [0.60, 0.20], color: [0.3, 0.3, 0.9, 1]}
  - {name: h, shape: box, size: [0.05, 0.05, 0.05], position: [0.49, 0.16], color: [0.5, 0.8, 0.5, 1], visible: false}
head: {max_fixations: 7}
"""


def test_clutter_every_unoccluded_object_fixated():
    # a, b, c stand 2.5 cm apart; g stands in the shadow of the 20 cm box f; h is hidden
    scenario = load_scenario(CLUTTER)
    run = run_vision(scenario, progress=False)
    by_name = {o.name: o for o in run.station.object_configs}
    for name in "abcdef":
        d = _dist_to_candidate(run, by_name[name])
        print(f"{name}: nearest candidate {100 * d:.1f} cm")
        assert d <= 0.02, name
    assert len(run.candidates) == 6 and run.objects_found == 6
    spec = scenario.grid.coarse_spec()
    truth = np.zeros(spec.shape, bool)
    for m in object_footprints(scenario, spec, run.station.object_configs).values():
        truth |= m
    a = auc(run.coarse.prob().ravel(), truth.ravel())
    print(f"clutter planning-grid AUC {a:.3f}, known {run.coarse.observed.mean():.3f}")
    assert a >= 0.88


def test_head_fixations_optional_and_max_fixations_checked():
    from scenex_drake.errors import ScenexError

    given = load_scenario("name: x\nhead:\n  fixations:\n    - point: [0.6, 0.1, 0.8]\n")
    assert len(given.head.fixations) == 1 and np.allclose(given.home_pan_tilt(), given.head.pan_tilt(
        given.head.fixations[0]))
    absent = load_scenario("name: x\nhead:\n  max_fixations: 2\n")
    assert absent.head.fixations == [] and absent.head.max_fixations == 2
    # the head starts on the wide look: the grid's centre on the table top
    g = absent.grid.coarse_spec()
    centre = absent.to_world(np.array([[g.origin[0] + g.extent[0] / 2, g.origin[1] + g.extent[1] / 2]]))[0]
    assert np.allclose(absent.wide_fixation().point, [centre[0], centre[1], absent.table.height])
    assert np.allclose(absent.home_pan_tilt(), absent.head.pan_tilt(absent.wide_fixation()))
    with pytest.raises(ScenexError, match=r"head.max_fixations must be an integer >= 1, got 0"):
        load_scenario("name: x\nhead:\n  max_fixations: 0\n")
