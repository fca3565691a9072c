"""The scenario turned into the parameters of the algorithms: the one place
where scenario fields (metres, the YAML's names) become ``core``, ``vision``
and ``planning`` configurations (cells, their own names)."""

from __future__ import annotations

import numpy as np

from scenex_drake.core.gp import GpConfig
from scenex_drake.core.grid import GridSpec
from scenex_drake.core.haptic import HapticConfig
from scenex_drake.core.planners import PlannerConfig
from scenex_drake.errors import ScenexError
from scenex_drake.planning.fingertip_ik import FingertipIk
from scenex_drake.sim import models as M
from scenex_drake.vision.pipeline import VisionParams
from scenex_drake.vision.projection import ProjectionParams
from scenex_drake.vision.segmentation import SegmentationParams
from scenex_drake.vision.stereo import CameraIntrinsics, SgbmParams


def gp_config(scenario) -> GpConfig:
    """The GP settings of a scenario: metres -> planning cells."""
    e, cell = scenario.exploration, scenario.grid.coarse_cell
    return GpConfig(kernel="se", length_scale=e.gp_length_scale / cell, signal_var=e.gp_signal_std ** 2,
                    noise_var=e.gp_noise_std ** 2, seed=e.seed)


def planner_config(scenario, strategy: str | None = None) -> PlannerConfig:
    """The planner settings of a scenario. ``ig``'s gain model takes the GP the loop
    runs (``gp_config``): its length scale in cells, its noise, and ``min_var`` 0,
    since the GpPredictor adds every measured cell (the synthetic benchmark's GP
    skips the uninformative ones; ``ig``'s defaults are that GP's)."""
    e, gp = scenario.exploration, gp_config(scenario)
    return PlannerConfig(strategy=strategy or e.strategy, alpha=e.alpha, delta=e.delta, n_samples=e.n_samples,
                         ig_length_scale=gp.length_scale, ig_noise_var=max(gp.noise_var + gp.jitter, 1e-6),
                         ig_min_var=0.0, ig_n_samples=e.ig_n_samples,
                         ig_sweep_length=max(1, round(e.ig_sweep_length / scenario.grid.coarse_cell)),
                         ig_plan_cost=e.ig_plan_cost, ig_prior_occ=e.ig_prior_occ, ig_node_floor=e.ig_node_floor,
                         ig_route_below=e.ig_route_below)


def world_grid_spec(scenario) -> GridSpec:
    """The planning grid with its origin moved from the table frame to world xy."""
    if abs(scenario.table.yaw) > 1e-12:
        raise ScenexError(f"table.yaw must be 0 for the closed loop (an axis-aligned table), "
                          f"got {scenario.table.yaw}")
    spec_T = scenario.grid.coarse_spec()
    origin_W = scenario.to_world(np.array([spec_T.origin]))[0]
    return GridSpec(spec_T.shape, spec_T.resolution, (float(origin_W[0]), float(origin_W[1])))


def fingertip_ik(arm_plant, scenario, plant_context=None) -> FingertipIk:
    """The fingertip IK on the station's controller plant (iiwa + welded hand)."""
    e = scenario.exploration
    return FingertipIk.on_plant(arm_plant, M.FINGERTIP_FRAME, M.IIWA_JOINTS, M.IIWA_BASE_FRAME,
                              q_nominal=np.asarray(scenario.robot.iiwa_q0, float), reach_radius=e.reach_radius,
                              plant_context=plant_context)


def camera_intrinsics(scenario) -> CameraIntrinsics:
    """Intrinsics of the station's cameras (Drake's CameraInfo(w, h, fov_y) convention)."""
    c = scenario.stereo
    return CameraIntrinsics.from_fov_y(c.width, c.height, c.vertical_fov())


def vision_params(scenario) -> VisionParams:
    """VisionParams from ``scenario.vision`` and ``scenario.stereo``; the rest default."""
    v = scenario.vision
    return VisionParams(
        sgbm=SgbmParams(num_disparities=v.num_disparities, block_size=v.block_size),
        segmentation=SegmentationParams(roi_radius=v.fovea_radius, init_radius=v.figure_init_radius,
                                        potts=v.potts),
        projection=ProjectionParams(p_occ_object=v.p_occ_object, p_occ_surface=v.p_occ_surface),
        max_depth=min(VisionParams().max_depth, scenario.stereo.far),
    )


def haptic_config(touch) -> HapticConfig:
    """The haptic model choices a TouchConfig sets (the rest keep defaults)."""
    return HapticConfig(quantile=touch.phi_quantile)
