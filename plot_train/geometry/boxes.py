"""KITTI 3D boxes: corners, angles, centres, bird's-eye view, 2D boxes and the horizontal flip.

Convention (all functions of this module; KITTI object devkit ``readme.txt``):
    Frame: KITTI rectified camera, x right, y down, z forward, metres.
    ``location`` (..., 3) is the centre of the box's BOTTOM face (largest y of the box).
    ``dims`` (..., 3) are (h, w, l) metres: h along -y (up), w along the object's z axis,
    l along the object's x axis (its heading).
    ``ry`` (...,) is the yaw about +y in [-pi, pi): object-frame points map to the camera as
    ``p_cam = R_y(ry) @ p_obj + location`` with R_y from :mod:`plot_train.geometry.rotations`.
    ry = 0: heading along camera +x (right); ry = -pi/2: along +z (away from the camera).
    ``alpha`` is the observation angle: alpha = ry - atan2(x, z), wrapped to [-pi, pi).
    "box7" arrays are (N, 7) ``[x, y, z, h, w, l, ry]`` with (x, y, z) the bottom centre.
    2D boxes are (N, 4) ``(left, top, right, bottom)`` pixels, pixel centres at integer
    coordinates (see :mod:`plot_train.geometry.camera`).

Corner order (the only place it is drawn; every other module refers here). Object frame, seen
from above (looking down along +y; page up = object +z, page right = object +x = heading):

              object +z (width)
                  ^
          3 ------+------ 0          bottom face, y = 0 (the location's height):
          |       |       |            0 = (+l/2, 0, +w/2)   1 = (+l/2, 0, -w/2)
          |       o-------+--> object +x (length, heading)
          |               |            2 = (-l/2, 0, -w/2)   3 = (-l/2, 0, +w/2)
          2 ------------- 1          top face, y = -h: corner i + 4 sits above corner i.

    Seen from the side:   7 ---- 4   y = -h
                          |      |
                          3 ---- 0   y = 0, front (+x) on the right

    Edges: bottom 0-1 1-2 2-3 3-0, top 4-5 5-6 6-7 7-4, vertical i-(i+4).
    (This is the order of the KITTI devkit's computeBox3D / MonoDETR's ``generate_corners3d``.)
"""

from __future__ import annotations

import numpy as np

from plot_train.geometry._check import check_shape
from plot_train.geometry.rotations import wrap_angle, yaw_to_matrix

__all__ = [
    "BOX_EDGES", "box_corners", "box7_corners", "ry_to_alpha", "alpha_to_ry", "wrap_angle",
    "bottom_to_center", "center_to_bottom", "bev_corners", "box2d_from_corners",
    "flip_horizontal_image", "flip_horizontal_u", "flip_horizontal_box2d", "flip_horizontal_alpha",
    "flip_horizontal_ry", "flip_horizontal_location", "flip_horizontal_box7",
]

# Unit-box corner signs in the order drawn above: (x / (l/2), y / h, z / (w/2)).
_X_SIGN = np.array([1, 1, -1, -1, 1, 1, -1, -1], dtype=np.float64)
_Y_SIGN = np.array([0, 0, 0, 0, -1, -1, -1, -1], dtype=np.float64)
_Z_SIGN = np.array([1, -1, -1, 1, 1, -1, -1, 1], dtype=np.float64)
BOX_EDGES = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4],
                      [0, 4], [1, 5], [2, 6], [3, 7]], dtype=np.int64)


def box_corners(location: np.ndarray, dims: np.ndarray, ry: np.ndarray) -> np.ndarray:
    """The 8 corners (..., 8, 3) of KITTI boxes in the camera frame, metres.

    Args: ``location`` (..., 3) bottom centres, ``dims`` (..., 3) (h, w, l), ``ry`` (...,).
    Convention: corner order as drawn in the module docstring.
    """
    loc = check_shape("location", location, ("*", 3))
    dims = check_shape("dims", dims, ("*", 3))
    ry = np.asarray(ry, dtype=np.float64)
    h, w, length = dims[..., 0:1], dims[..., 1:2], dims[..., 2:3]
    obj = np.stack([_X_SIGN * length / 2.0, _Y_SIGN * h, _Z_SIGN * w / 2.0], axis=-1)  # (..., 8, 3)
    R = yaw_to_matrix(ry)
    return obj @ np.swapaxes(R, -1, -2) + loc[..., None, :]


def box7_corners(box7: np.ndarray) -> np.ndarray:
    """Corners (N, 8, 3) of box7 rows ``[x, y, z, h, w, l, ry]`` (see :func:`box_corners`)."""
    b = check_shape("box7", box7, ("*", 7))
    return box_corners(b[..., 0:3], b[..., 3:6], b[..., 6])


def ry_to_alpha(ry, x, z):
    """Observation angle alpha = ry - atan2(x, z), wrapped to [-pi, pi) (radians; x, z metres)."""
    return wrap_angle(np.asarray(ry, dtype=np.float64) - np.arctan2(x, z))


def alpha_to_ry(alpha, x, z):
    """Yaw ry = alpha + atan2(x, z), wrapped to [-pi, pi); inverse of :func:`ry_to_alpha`."""
    return wrap_angle(np.asarray(alpha, dtype=np.float64) + np.arctan2(x, z))


def bottom_to_center(location: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """Geometric box centres (..., 3) from KITTI bottom centres: y - h / 2 (y points down)."""
    loc = check_shape("location", location, ("*", 3))
    dims = check_shape("dims", dims, ("*", 3))
    out = np.broadcast_to(loc, np.broadcast_shapes(loc.shape, dims.shape)).copy()
    out[..., 1] = out[..., 1] - dims[..., 0] / 2.0
    return out


def center_to_bottom(center: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """KITTI bottom centres (..., 3) from geometric centres: y + h / 2. Inverse of :func:`bottom_to_center`."""
    c = check_shape("center", center, ("*", 3))
    dims = check_shape("dims", dims, ("*", 3))
    out = np.broadcast_to(c, np.broadcast_shapes(c.shape, dims.shape)).copy()
    out[..., 1] = out[..., 1] + dims[..., 0] / 2.0
    return out


def bev_corners(location: np.ndarray, dims: np.ndarray, ry: np.ndarray) -> np.ndarray:
    """Bird's-eye-view rectangles (..., 4, 2) as (x, z) metres: corners 0-3 of the module diagram.

    The order 0 -> 1 -> 2 -> 3 runs clockwise in a plot with x to the right and z up for every ry
    (a rotation about +y keeps the orientation).
    """
    c = box_corners(location, dims, ry)
    return c[..., :4, :][..., [0, 2]]


def box2d_from_corners(corners: np.ndarray, K: np.ndarray, width: int, height: int,
                       near: float = 0.1) -> np.ndarray:
    """Tight 2D boxes (N, 4) ltrb (pixels) of projected 3D boxes, clipped to the image.

    The box is first clipped to the half-space z >= ``near`` (metres): its corners in front of
    that plane plus the points where its 12 edges cross it are projected, so a box that reaches
    behind the camera still gets the right extent. The result is clipped to [0, width - 1] x
    [0, height - 1] (KITTI's label range). A box with nothing in front of the near plane gives
    (0, 0, 0, 0); a box wholly outside the image gives a zero-area box on the border: treat
    ``right <= left or bottom <= top`` as not visible.
    Args: ``corners`` (N, 8, 3) camera-frame metres in the module's corner order, ``K`` (3, 3).
    """
    C = check_shape("corners", corners, ("*", 8, 3))
    K = check_shape("K", K, (3, 3))
    lead = C.shape[:-2]
    C = C.reshape(-1, 8, 3)
    a, b = C[:, BOX_EDGES[:, 0]], C[:, BOX_EDGES[:, 1]]  # (N, 12, 3)
    za, zb = a[..., 2], b[..., 2]
    crosses = (za - near) * (zb - near) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(crosses, (near - za) / (zb - za), 0.0)
    cut = a + f[..., None] * (b - a)
    pts = np.concatenate([C, cut], axis=1)  # (N, 20, 3)
    use = np.concatenate([C[..., 2] >= near, crosses], axis=1)
    z = np.where(use, pts[..., 2], 1.0)
    hom = pts @ K.T
    u = np.where(use, hom[..., 0] / z, np.nan)
    v = np.where(use, hom[..., 1] / z, np.nan)
    any_use = use.any(axis=1)
    out = np.zeros((C.shape[0], 4))
    if any_use.any():
        uu, vv = u[any_use], v[any_use]
        box = np.stack([np.nanmin(uu, 1), np.nanmin(vv, 1), np.nanmax(uu, 1), np.nanmax(vv, 1)], 1)
        box[:, [0, 2]] = np.clip(box[:, [0, 2]], 0, width - 1)
        box[:, [1, 3]] = np.clip(box[:, [1, 3]], 0, height - 1)
        out[any_use] = box
    return out.reshape(lead + (4,))


# --- horizontal flip -------------------------------------------------------------------------
# Convention: the image flip is cv2.flip(image, 1), which moves pixel column c to W - 1 - c.
# With pixel centres at integer coordinates, every continuous coordinate maps u -> W - 1 - u
# (the image extent [-0.5, W - 0.5] maps onto itself). K is kept unchanged, so the 3D labels
# are changed so that they project to the flipped pixels.


def flip_horizontal_image(image: np.ndarray) -> np.ndarray:
    """Mirror an (H, W, ...) image left-right (same as ``cv2.flip(image, 1)``), contiguous copy."""
    return np.ascontiguousarray(np.asarray(image)[:, ::-1])


def flip_horizontal_u(u, width: int):
    """Flipped pixel u-coordinates: u' = W - 1 - u (see the flip convention above)."""
    return (width - 1) - np.asarray(u, dtype=np.float64)


def flip_horizontal_box2d(boxes: np.ndarray, width: int) -> np.ndarray:
    """Flipped ltrb boxes (N, 4): (W - 1 - right, top, W - 1 - left, bottom)."""
    b = check_shape("boxes", boxes, ("*", 4))
    out = b.copy()
    out[..., 0] = (width - 1) - b[..., 2]
    out[..., 2] = (width - 1) - b[..., 0]
    return out


def flip_horizontal_alpha(alpha):
    """Flipped observation angle: alpha' = pi - alpha, wrapped to [-pi, pi).

    The object's appearance relative to its viewing ray is mirrored, so this holds exactly.
    """
    return wrap_angle(np.pi - np.asarray(alpha, dtype=np.float64))


def flip_horizontal_ry(ry):
    """Yaw mirrored in the camera's y-z plane (x -> -x): ry' = pi - ry, wrapped to [-pi, pi).

    Exact for labels only when the principal point is the image centre (cx = (W - 1) / 2).
    For a real K use :func:`flip_horizontal_box7`, which keeps alpha = ry - atan2(x, z).
    """
    return wrap_angle(np.pi - np.asarray(ry, dtype=np.float64))


def flip_horizontal_location(location: np.ndarray, K: np.ndarray, width: int) -> np.ndarray:
    """3D points (..., 3) that project, with the same K, to the flipped pixels; y and z unchanged.

    From u = (fx x + s y) / z + cx and u' = W - 1 - u:
    x' = ((W - 1 - 2 cx) z - fx x - 2 s y) / fx  (s = K[0, 1], the skew, normally 0).
    On KITTI (W = 1242, cx ~ 604, fx ~ 707) that is x' ~ -x + 0.047 z, not -x.
    """
    loc = check_shape("location", location, ("*", 3))
    K = check_shape("K", K, (3, 3))
    fx, s, cx = K[0, 0], K[0, 1], K[0, 2]
    out = loc.copy()
    out[..., 0] = ((width - 1 - 2.0 * cx) * loc[..., 2] - fx * loc[..., 0] - 2.0 * s * loc[..., 1]) / fx
    return out


def flip_horizontal_box7(box7: np.ndarray, K: np.ndarray, width: int) -> np.ndarray:
    """Flip box7 labels (N, 7) with the image (same K): location by :func:`flip_horizontal_location`,
    alpha' = pi - alpha, and ry' = alpha' + atan2(x', z') so the label stays self-consistent.

    ry' equals pi - ry exactly when cx = (W - 1) / 2; otherwise it differs by about
    (W - 1 - 2 cx) / fx radians (~0.047 on KITTI), the rotation that best keeps the mirrored box
    on the mirrored pixels. No rigid box can match exactly when cx != (W - 1) / 2: for a 4.2 m
    car the 2D box of the flipped label is off the flipped 2D box by up to ~60 / z pixels
    (z in metres), about half the error of plain pi - ry (tests/geometry/test_geo_boxes.py).
    h, w, l and y, z are unchanged.
    """
    b = check_shape("box7", box7, ("*", 7))
    out = b.copy()
    loc2 = flip_horizontal_location(b[..., 0:3], K, width)
    alpha = ry_to_alpha(b[..., 6], b[..., 0], b[..., 2])
    out[..., 0:3] = loc2
    out[..., 6] = alpha_to_ry(flip_horizontal_alpha(alpha), loc2[..., 0], loc2[..., 2])
    return out
