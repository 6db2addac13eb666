"""The detector's own small camera maths (so ``monodetr`` needs nothing but torch).

Convention: KITTI's rectified camera frame, camera 0's (the frame of ``label_2``), which P2 projects
into image 2 -- x right, y down, z forward, metres.
``P2`` is the (3, 4) projection of the *network image* (pixels, u right, v down, pixel centres at
integers): ``[u*s, v*s, s] = P2 @ [x, y, z, 1]``. KITTI's P2 has a translation column
``(tx, ty, tz)`` (camera 2 sits ~6 cm left of camera 0, the rect frame's origin), so
``s = z + tz`` and both directions below keep that column exactly.
"""

from __future__ import annotations

import torch
from torch import Tensor


def project_rect_to_image(points: Tensor, P2: Tensor) -> tuple[Tensor, Tensor]:
    """Project rect-frame points to pixels.

    Convention: points (..., N, 3) metres in the rect camera frame; P2 (..., 3, 4).
    Returns uv (..., N, 2) pixels and the projective depth s = z + tz (..., N).
    """
    homo = torch.cat([points, torch.ones_like(points[..., :1])], dim=-1)
    proj = homo @ P2.transpose(-1, -2)
    s = proj[..., 2]
    return proj[..., :2] / s.unsqueeze(-1).clamp(min=1e-6), s


def image_to_rect(uv: Tensor, depth: Tensor, P2: Tensor) -> Tensor:
    """Back-project pixels with known rect-frame depth z to 3D points; exact inverse of the above.

    Convention: uv (..., N, 2) pixels, depth (..., N) = rect-frame z in metres, P2 (..., 3, 4)
    with P2[:, :3] = [[fu, 0, cu], [0, fv, cv], [0, 0, 1]] and translation column (tx, ty, tz).
    From u (z + tz) = fu x + cu z + tx:  x = (u (z + tz) - cu z - tx) / fu; likewise for y.
    Returns (..., N, 3) metres.
    """
    fu = P2[..., 0, 0].unsqueeze(-1)
    fv = P2[..., 1, 1].unsqueeze(-1)
    cu = P2[..., 0, 2].unsqueeze(-1)
    cv = P2[..., 1, 2].unsqueeze(-1)
    tx = P2[..., 0, 3].unsqueeze(-1)
    ty = P2[..., 1, 3].unsqueeze(-1)
    tz = P2[..., 2, 3].unsqueeze(-1)
    s = depth + tz
    x = (uv[..., 0] * s - cu * depth - tx) / fu
    y = (uv[..., 1] * s - cv * depth - ty) / fv
    return torch.stack([x, y, depth], dim=-1)


def wrap_angle(a: Tensor) -> Tensor:
    """Wrap radians to [-pi, pi)."""
    return torch.remainder(a + torch.pi, 2 * torch.pi) - torch.pi
