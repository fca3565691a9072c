"""Seeded grey speckle textures that give stereo matching something to match.

Semi-global matching fails on uniformly coloured surfaces (no texture, no
unique match). Rendered with Drake's ``phong/diffuse_map`` the texture is
multiplied by the diffuse colour, so a grey texture varies brightness but
keeps the hue and roughly the saturation that the colour histograms of the
segmentation rely on.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from scenex_drake import MODELS_DIR

#: the texture file the models refer to (``package://scenex/textures/speckle.png``)
SPECKLE_PNG = MODELS_DIR / "textures" / "speckle.png"


def speckle_texture(size: int = 512, seed: int = 0, blur_px: float = 1.2, low: float = 0.45) -> np.ndarray:
    """Grey speckle image (size, size, 3) uint8 with values in [low*255, 255].

    Args:
        size: edge length (px).
        seed: random seed; same seed, same texture.
        blur_px: Gaussian blur sigma (px); keeps speckles a few pixels wide
            after rendering so matching is well conditioned.
        low: darkest grey level as a fraction of white.
    """
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.random((size, size)).astype(np.float32), (0, 0), blur_px)
    noise = (noise - noise.min()) / max(float(np.ptp(noise)), 1e-9)
    grey = np.round(255 * (low + (1.0 - low) * noise)).astype(np.uint8)
    return np.dstack([grey] * 3)


def write_speckle(path: Path = SPECKLE_PNG, size: int = 512, seed: int = 0) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), speckle_texture(size, seed))
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Write the seeded grey speckle texture used on rendered models.")
    parser.add_argument("--out", type=Path, default=SPECKLE_PNG, help="output PNG (default: %(default)s)")
    parser.add_argument("--size", type=int, default=512, help="edge length in pixels (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    args = parser.parse_args(argv)
    print(write_speckle(args.out, args.size, args.seed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
