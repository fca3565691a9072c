"""Colour classes the replay tests look for in Chromium screenshots."""

import cv2
import numpy as np

from scenex_drake.browser import CHROMIUM, screenshot

__all__ = ["CHROMIUM", "colour_masks", "screenshot"]


def colour_masks(png) -> dict:
    """Pixel masks of a screenshot: the grid's unknown blue (UNKNOWN_RGBA under
    the scene lights), the iiwa's orange links, the path's green target marker, the hand's
    yellow pads and black fingers;
    and ``spread``, the largest per-channel standard deviation (0 = one flat colour)."""
    bgr = cv2.imread(str(png), cv2.IMREAD_COLOR)
    assert bgr is not None, f"{png} is not an image"
    img = bgr[..., ::-1].astype(float) / 255.0
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return {
        "shape": bgr.shape[:2],
        "blue": (b > 0.5) & (b - r > 0.3) & (b - g > 0.2),
        "orange": (r > 0.5) & (r - b > 0.35) & (g > 0.25 * r) & (g < 0.7 * r),
        "green": (g > 0.45) & (g - r > 0.3) & (g - b > 0.15),
        # the hand: yellow tactile pads on black fingers
        "yellow": (r > 0.6) & (g > 0.5) & (b < 0.35) & (np.abs(r - g) < 0.25),
        "black": (r < 0.2) & (g < 0.2) & (b < 0.2),
        "spread": float(img.reshape(-1, 3).std(axis=0).max()),
    }
