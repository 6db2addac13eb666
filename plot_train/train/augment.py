"""Training augmentations of a KITTI frame: photometric distortion, the draw of a horizontal flip,
scale + shift.

Convention: image pixels (u right, v down) with pixel centres at integer coordinates. The flip
of labels and P2 is :mod:`plot_train.data.kitti.flip` (``flip_object``, ``flip_P2``).

The scale / shift is MonoDETR's ``get_affine_transform`` with rotation 0: a *uniform* scale
s = W_out / crop_w about the crop centre, which lands at the output centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


def photometric_distort(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """SSD-style photometric distortion of an HxWx3 uint8 RGB image (MonoDETR ``pd.py``):
    each step with probability 0.5 -- brightness +-32, contrast x[0.5, 1.5] (before or after the
    colour steps), saturation x[0.5, 1.5], hue +-18 degrees."""
    img = image.astype(np.float32)
    if rng.random() < 0.5:
        img += rng.uniform(-32, 32)
    contrast_first = rng.random() < 0.5

    def contrast(x: np.ndarray) -> np.ndarray:
        return x * rng.uniform(0.5, 1.5) if rng.random() < 0.5 else x

    if contrast_first:
        img = contrast(img)
    hsv = cv2.cvtColor(np.clip(img, 0, 255).astype(np.uint8), cv2.COLOR_RGB2HSV).astype(np.float32)
    if rng.random() < 0.5:
        hsv[..., 1] = np.clip(hsv[..., 1] * rng.uniform(0.5, 1.5), 0, 255)
    if rng.random() < 0.5:  # OpenCV's uint8 hue is in [0, 180): 18 degrees = 9 units
        hsv[..., 0] = (hsv[..., 0] + rng.uniform(-9, 9)) % 180
    img = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB).astype(np.float32)
    if not contrast_first:
        img = contrast(img)
    return np.clip(img, 0, 255).astype(np.uint8)


def affine_matrix(center: np.ndarray, crop_width: float, out_size: tuple[int, int]) -> np.ndarray:
    """(3, 3) map from source pixels to output pixels: uniform scale out_w / crop_width about
    ``center`` (source pixels), which goes to the output centre ((W - 1) / 2, (H - 1) / 2) for
    out_size = (W, H) (pixel centres at integers, so that flipping commutes with the resize)."""
    s = out_size[0] / crop_width
    return np.array([[s, 0.0, (out_size[0] - 1) / 2 - s * center[0]],
                     [0.0, s, (out_size[1] - 1) / 2 - s * center[1]],
                     [0.0, 0.0, 1.0]])


def warp_image(image: np.ndarray, A: np.ndarray, out_size: tuple[int, int]) -> np.ndarray:
    """Apply the affine ``A`` (source -> output pixels) to an HxWx3 image, bilinear, zeros outside."""
    return cv2.warpAffine(image, A[:2], out_size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                          borderValue=0)


@dataclass(frozen=True)
class AugmentDraw:
    """One draw of the random augmentation of a frame.

    flip: mirror horizontally; crop_scale: crop size / image size (1 = none; the depth targets
    are multiplied by it); shift: (du, dv) pixels of the crop centre from the image centre.
    """

    flip: bool = False
    crop_scale: float = 1.0
    shift: tuple[float, float] = (0.0, 0.0)
    photometric: bool = False


def draw_augmentation(rng: np.random.Generator, image_wh: tuple[int, int], *, photometric: bool,
                      flip_prob: float, crop_prob: float, scale: float, shift: float) -> AugmentDraw:
    """Sample an :class:`AugmentDraw` (image_wh = (W, H) pixels of the source image); MonoDETR's
    ``kitti_dataset.py`` distributions: scale ~ N(1, scale) clipped to 1 +- scale, shift ~
    N(0, shift) x size clipped to +-2 shift x size."""
    W, H = image_wh
    flip = bool(rng.random() < flip_prob)
    crop_scale, du, dv = 1.0, 0.0, 0.0
    if rng.random() < crop_prob:
        crop_scale = float(np.clip(rng.normal() * scale + 1, 1 - scale, 1 + scale))
        du = float(W * np.clip(rng.normal() * shift, -2 * shift, 2 * shift))
        dv = float(H * np.clip(rng.normal() * shift, -2 * shift, 2 * shift))
    return AugmentDraw(flip=flip, crop_scale=crop_scale, shift=(du, dv), photometric=photometric)
