"""Training augmentations of a KITTI frame: photometric distortion, horizontal flip, scale + shift.

Convention: image pixels (u right, v down) with pixel centres at integer coordinates, so a
horizontal flip of an image W pixels wide maps u -> W - 1 - u; 3D in the rect camera frame
(x right, y down, z forward, metres). The flip mirrors the world about the camera's y-z plane
(x -> -x) and rewrites P2 so that the mirrored world projects onto the mirrored image exactly:
P2' = F P2 S with F = [[-1, 0, W - 1], [0, 1, 0], [0, 0, 1]] and S = diag(-1, 1, 1, 1), i.e.
fu, fv unchanged, cu -> W - 1 - cu, tx -> (W - 1) tz - tx. Yaw and alpha become pi - angle.
(MonoDETR flips boxes and angles the same way and refits P2 in ``Calibration.flip``.)

The scale / shift is MonoDETR's ``get_affine_transform`` with rotation 0: a *uniform* scale
s = W_out / crop_w about the crop centre, which lands at the output centre.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import cv2
import numpy as np

from plot_train.data.kitti.objects import KittiObject


def wrap(a: float) -> float:
    """Radians to [-pi, pi)."""
    return float((a + np.pi) % (2 * np.pi) - np.pi)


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


def flip_P2(P2: np.ndarray, width: int) -> np.ndarray:
    """P2 of the horizontally flipped image for the x-mirrored world (module docstring)."""
    F = np.array([[-1.0, 0.0, width - 1.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    S = np.diag([-1.0, 1.0, 1.0, 1.0])
    return F @ np.asarray(P2, dtype=np.float64) @ S


def flip_object(obj: KittiObject, width: int) -> KittiObject:
    """The object in the flipped image / x-mirrored world: bbox u -> W - 1 - u, x -> -x,
    ry -> pi - ry, alpha -> pi - alpha (both wrapped to [-pi, pi)). DontCare-style rows (no 3D
    box) keep their 3D fields."""
    out = copy.deepcopy(obj)
    x1, y1, x2, y2 = obj.bbox
    out.bbox = np.array([width - 1 - x2, y1, width - 1 - x1, y2])
    if obj.dims[0] > 0:
        out.location = obj.location * np.array([-1.0, 1.0, 1.0])
        out.ry = wrap(np.pi - obj.ry)
    if obj.alpha > -10 + 1e-6:
        out.alpha = wrap(np.pi - obj.alpha)
    return out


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
