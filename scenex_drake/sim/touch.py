"""Wires the touch systems (TactileArray -> ContactDetector) onto a station."""

from __future__ import annotations

from pydrake.systems.framework import DiagramBuilder

from scenex_drake.core.haptic import HapticConfig
from scenex_drake.sim import models as M
from scenex_drake.sim.scenario import TouchConfig
from scenex_drake.systems.contact_detector import ContactDetector
from scenex_drake.systems.tactile_array import TactileArray, finger_pads


def haptic_config(touch: TouchConfig) -> HapticConfig:
    """The haptic model choices a TouchConfig sets (the rest keep defaults)."""
    return HapticConfig(quantile=touch.phi_quantile)


def add_touch(builder: DiagramBuilder, station, touch: TouchConfig | None = None,
              finger: str = M.EXPLORING_FINGER, haptic: HapticConfig | None = None):
    """Adds a TactileArray and a ContactDetector for ``finger``'s two pads.

    Args:
        builder: the builder that already holds ``station.diagram``.
        station: a ``scenex_drake.sim.station.Station`` (its ``contact_results``
            and ``body_poses`` outputs are connected).
        touch: sampling rate, noise, calibration frames, phi quantile, seed
            (default ``TouchConfig()``).
        finger: the exploring finger (``f3`` in ``models/sdh2_hand.sdf``).
        haptic: full haptic model choices; default from ``touch``.

    Returns:
        (tactile_array, contact_detector), both added to ``builder``.
    """
    touch = touch or TouchConfig()
    period = 1.0 / float(touch.sample_rate)
    pads = finger_pads(finger)
    tactile = builder.AddSystem(TactileArray(
        station.plant, station.scene_graph.model_inspector(), pads, period=period,
        noise_std=touch.noise_std, seed=touch.seed))
    builder.Connect(station.diagram.GetOutputPort("contact_results"), tactile.GetInputPort("contact_results"))
    builder.Connect(station.diagram.GetOutputPort("body_poses"), tactile.GetInputPort("body_poses"))
    detector = builder.AddSystem(ContactDetector(
        {p.name: p.rows * p.cols for p in pads}, period=period, n_calibration=touch.calibration_frames,
        config=haptic or haptic_config(touch)))
    for p in pads:
        builder.Connect(tactile.GetOutputPort(f"{p.name}_pressure"), detector.GetInputPort(f"{p.name}_pressure"))
    return tactile, detector
