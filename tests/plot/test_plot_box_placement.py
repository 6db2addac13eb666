"""Box placement from partial clouds (issue 14): visible-face anchoring, completion, the road plane.

Ground truth: a KITTI box (bottom centre, h w l, ry) seen from the camera centre (the origin); its
cloud is dense points on the vertical faces whose outward normal points toward the camera (corners
included, so 0 / 100 percentile extents are exact), optionally cut short along an axis of which only
the near face is in view (a grazing flank, an occluded tail).
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from plot_train.geometry.boxes import box_corners
from plot_train.geometry.rotations import yaw_to_matrix
from plot_train.plot.boxes import fit_track_boxes
from plot_train.plot.config import BoxConfig, PlotConfig
from plot_train.plot.flags import BoxFlag
from plot_train.plot.ground import GroundPlane, fit_ground_plane, frame_ground_planes

# exact extents, no pad: the fit is then pure geometry
EXACT = dict(extent_low=0.0, extent_high=100.0, height_low=0.0, height_high=100.0, ground_bottom=False)
OFF = dict(anchor_visible_faces=False, completion="fraction", ground_bottom=False)


def visible_face_cloud(loc, dims, ry, keep=1.0, n=12, cut=(0, 2)):
    """(points (m, 3) camera frame, one_sided {0: bool, 2: bool}) of the box's vertical faces that
    face the camera centre; along each one-sided object axis in ``cut`` (0 = x / l, 2 = z / w) only
    the share ``keep`` of the extent nearest the camera is kept."""
    h, w, length = dims
    R = yaw_to_matrix(ry)
    cam = -R.T @ np.asarray(loc, float)  # the camera centre in the box's frame (bottom centre = 0)
    half = {0: length / 2, 2: w / 2}
    one_sided = {c: bool(abs(cam[c]) > half[c]) for c in (0, 2)}
    s = np.linspace(-1, 1, n)
    ys = np.linspace(-h, 0, n)
    faces = []
    for c, other in ((0, 2), (2, 0)):
        if not one_sided[c]:
            continue
        a, y = np.meshgrid(s * half[other], ys)
        q = np.zeros((a.size, 3))
        q[:, c] = np.sign(cam[c]) * half[c]
        q[:, other] = a.ravel()
        q[:, 1] = y.ravel()
        faces.append(q)
    q = np.concatenate(faces)
    for c in cut:
        if one_sided[c] and keep < 1:
            near = np.sign(cam[c]) * half[c]
            q = q[np.abs(q[:, c] - near) <= keep * 2 * half[c] + 1e-9]
    return q @ R.T + np.asarray(loc, float), one_sided


def _fit(points, ry, prior, **kw):
    cfg = BoxConfig(size_priors={"Car": tuple(prior)}, **{**EXACT, **kw})
    return fit_track_boxes({0: points}, {0: ry}, "Car", cfg, pad_px=0.0, fy=1.0, ground=None)[0]


def _near_face(points, box, col):
    """(box's near face, the points' nearest coordinate) along object axis ``col`` (the camera side)."""
    R = yaw_to_matrix(box.ry)
    c = (R.T @ box.location)[col]
    half = box.dims[2] / 2 if col == 0 else box.dims[1] / 2
    local = points @ R
    if c > 0:  # the camera (0) lies on the low side
        return c - half, local[:, col].min()
    return c + half, local[:, col].max()


boxes_and_views = st.tuples(
    st.floats(1.2, 2.2), st.floats(1.4, 2.2), st.floats(3.0, 6.0),  # h, w, l
    st.floats(4.0, 40.0), st.floats(-1.0, 1.0),  # distance (m), bearing (rad) of the box from the camera
    st.floats(-np.pi, np.pi), st.floats(0.2, 1.0),  # ry, share of a one-sided extent kept
)


@settings(max_examples=150, deadline=None)
@given(boxes_and_views)
def test_property_completed_box_is_the_truth_when_the_prior_is(v):
    h, w, length, dist, bearing, ry, keep = v
    loc = np.array([dist * np.sin(bearing), 1.65, dist * np.cos(bearing)])
    pts, one_sided = visible_face_cloud(loc, (h, w, length), ry, keep)
    assume(any(one_sided.values()))  # the camera is not inside the box's footprint
    box = _fit(pts, ry, (h, w, length))
    np.testing.assert_allclose(box.dims, [h, w, length], atol=1e-6)
    np.testing.assert_allclose(box.location, loc, atol=1e-6)
    if keep < 0.99 or not all(one_sided.values()):  # an extent was short of the truth
        assert BoxFlag.SIZE_PRIOR_AXIS in box.flags


@settings(max_examples=150, deadline=None)
@given(boxes_and_views, st.floats(1.0, 1.6))
def test_property_near_faces_stay_on_the_points_and_the_rest_lies_behind(v, prior_scale):
    """With any prior at least the visible extent, the faces that look at the camera are where the
    points put them and every point is inside the box: the unseen extent went away from the camera."""
    h, w, length, dist, bearing, ry, keep = v
    loc = np.array([dist * np.sin(bearing), 1.65, dist * np.cos(bearing)])
    pts, one_sided = visible_face_cloud(loc, (h, w, length), ry, keep)
    assume(any(one_sided.values()))
    box = _fit(pts, ry, np.array([h, w, length]) * prior_scale)
    for col in (0, 2):
        if one_sided[col]:
            face, nearest = _near_face(pts, box, col)
            assert face == pytest.approx(nearest, abs=1e-6)
    R = yaw_to_matrix(box.ry)
    local = (pts - box.location) @ R
    assert (np.abs(local[:, 0]) <= box.dims[2] / 2 + 1e-6).all()
    assert (np.abs(local[:, 2]) <= box.dims[1] / 2 + 1e-6).all()


def test_partial_flank_is_completed_behind_the_near_face_where_the_old_rule_left_it_short():
    """A van-like case: a car ahead-left, 2.9 of its 3.9 m flank seen (over 0.6 of the prior, so the
    old rule never completes it): the old box sits ~0.5 m toward the camera, the new one on the truth."""
    dims, ry = (1.5, 1.6, 3.9), -np.pi / 2  # heading along +z, away from the camera
    loc = np.array([-3.5, 1.65, 12.0])
    pts, one_sided = visible_face_cloud(loc, dims, ry, keep=2.9 / 3.9, cut=(0,))
    assert one_sided == {0: True, 2: True}
    new = _fit(pts, ry, dims)
    old = _fit(pts, ry, dims, **OFF)
    assert np.linalg.norm(new.location - loc) < 1e-6
    seen = pts[:, 2].max() - pts[:, 2].min()  # ~2.9 m (the cut falls on the sampling grid)
    assert old.location[2] == pytest.approx(loc[2] - (3.9 - seen) / 2, abs=1e-6)  # toward the camera
    assert loc[2] - old.location[2] > 0.4
    assert BoxFlag.SIZE_PRIOR_AXIS in new.flags and BoxFlag.SIZE_PRIOR_AXIS not in old.flags


def test_an_axis_across_the_ray_never_grows_to_one_side():
    """The rear face of a car straight ahead, its yaw 90 deg off (the face reads as the length): the
    old rule grows that axis by the prior toward the sign of x (an arbitrary side); now the axis is
    seen side-on, so it is not completed, and under the fraction rule it grows symmetrically."""
    dims, true_ry = (1.5, 1.6, 3.9), -np.pi / 2
    loc = np.array([0.3, 1.65, 10.0])
    pts, _ = visible_face_cloud(loc, dims, true_ry)
    wrong_ry = 0.0  # length along camera x: across the ray
    prior = (1.5, 1.6, 3.9)
    old = _fit(pts, wrong_ry, prior, **OFF)
    new = _fit(pts, wrong_ry, prior)
    sym = _fit(pts, wrong_ry, prior, completion="fraction")
    x_mid = (pts[:, 0].min() + pts[:, 0].max()) / 2
    assert abs(old.location[0] - x_mid) > 1.0  # grown to one side
    assert new.location[0] == pytest.approx(x_mid, abs=1e-6) and new.dims[2] == pytest.approx(1.6, abs=1e-6)
    assert sym.location[0] == pytest.approx(x_mid, abs=1e-6) and sym.dims[2] == pytest.approx(3.9, abs=1e-6)


def test_no_completion_without_the_prior_and_anchoring_alone_keeps_the_near_face():
    dims, ry = (1.5, 1.6, 3.9), -np.pi / 2
    loc = np.array([2.0, 1.65, 15.0])
    pts, _ = visible_face_cloud(loc, dims, ry, keep=0.5, cut=(0,))
    box = _fit(pts, ry, dims, complete_flat_axes=False)
    assert BoxFlag.SIZE_PRIOR_AXIS not in box.flags
    assert box.dims[2] == pytest.approx(np.ptp(pts[:, 2]), abs=1e-6)  # the visible extent only
    assert box.dims[2] < 2.0
    face, nearest = _near_face(pts, box, 0)
    assert face == pytest.approx(nearest, abs=1e-6)


def test_anchoring_over_frames_keeps_each_frames_near_face():
    """One track, three frames: the cloud of each frame sees a different share of the flank; the
    track size is the median, and each frame's box keeps that frame's near face."""
    dims, ry = (1.5, 1.6, 3.9), -np.pi / 2
    loc = np.array([-3.0, 1.65, 14.0])
    clouds, yaws = {}, {}
    for t, keep in enumerate((0.4, 0.6, 0.8)):
        clouds[t], _ = visible_face_cloud(loc, dims, ry, keep)
        yaws[t] = ry
    cfg = BoxConfig(size_priors={"Car": dims}, **EXACT)
    out = fit_track_boxes(clouds, yaws, "Car", cfg, pad_px=0.0, fy=1.0, ground=None)
    for t, box in out.items():
        np.testing.assert_allclose(box.location, loc, atol=1e-6)
        face, nearest = _near_face(clouds[t], box, 0)
        assert face == pytest.approx(nearest, abs=1e-6)


# ---------------------------------------------------------------------------------- the road
def _flat_ground(z0=0.0, z1=40.0, y=1.65):
    """The road y = ``y`` (camera frame), its inliers seen on x in [-20, 20], z in [z0, z1]."""
    g = np.stack(np.meshgrid(np.linspace(-20, 20, 41), np.linspace(z0, z1, 41)), -1).reshape(-1, 2)
    return GroundPlane(np.array([0.0, -1.0, 0.0]), y, g)


@pytest.mark.parametrize("cut,moved", [(0.3, True), (0.8, False)])
def test_bottom_goes_down_to_the_road_when_the_wheels_are_cut(cut, moved):
    dims, ry = (1.5, 1.6, 3.9), -np.pi / 2
    loc = np.array([0.5, 1.65, 12.0])
    pts, _ = visible_face_cloud(loc, dims, ry)
    pts = pts[pts[:, 1] <= loc[1] - cut + 1e-9]  # the 2D box cut the lowest `cut` metres
    cfg = BoxConfig(size_priors={"Car": dims}, **{**EXACT, "ground_bottom": True})  # ground_max_gap 0.5
    box = fit_track_boxes({0: pts}, {0: ry}, "Car", cfg, pad_px=0.0, fy=1.0, ground={0: _flat_ground()})[0]
    if moved:
        assert box.location[1] == pytest.approx(1.65, abs=1e-9) and box.dims[0] == pytest.approx(1.5, abs=1e-6)
        assert BoxFlag.GROUND in box.flags
    else:  # a gap over ground_max_gap: the plane is not this object's road
        assert box.location[1] == pytest.approx(pts[:, 1].max(), abs=1e-6) and BoxFlag.GROUND not in box.flags
    far = fit_track_boxes({0: pts}, {0: ry}, "Car", cfg, pad_px=0.0, fy=1.0,
                          ground={0: _flat_ground(z0=25.0)})[0]  # the road seen only far beyond the box
    assert BoxFlag.GROUND not in far.flags


def test_ground_plane_of_a_ray_cast_frame_is_the_road(scene):
    """The fake world's road is y = 1.65 in every camera (the camera drives on it without pitch)."""
    cfg = BoxConfig()
    for t in (0, 6):
        inst = scene.instance_map(t) >= 0
        plane = fit_ground_plane(scene.depth(t), inst, scene.K, cfg, np.random.default_rng(0))
        assert plane is not None
        for x, z in ((0.0, 8.0), (-3.0, 20.0), (4.0, 30.0)):
            assert plane.y_at(x, z) == pytest.approx(1.65, abs=0.01)
        assert plane.support(0.0, 10.0, 5.0) > cfg.ground_min_support


@settings(max_examples=40, deadline=None)
@given(st.floats(1.2, 2.0), st.floats(-8.0, 8.0), st.floats(-8.0, 8.0), st.integers(0, 1000))
def test_property_tilted_road_plane_is_recovered_from_sparse_noisy_depth(height, pitch_deg, roll_deg, seed):
    """A LiDAR-like sparse depth map of a tilted road (plus a wall and clutter) gives the plane back."""
    rng = np.random.default_rng(seed)
    W, H, f = 400, 150, 300.0
    K = np.array([[f, 0, W / 2], [0, f, H / 2], [0, 0, 1.0]])
    p, r = np.radians(pitch_deg), np.radians(roll_deg)
    n = np.array([np.sin(r), -np.cos(r) * np.cos(p), np.cos(r) * np.sin(p)])  # up, tilted
    n /= np.linalg.norm(n)
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    rays = np.stack([(u - W / 2) / f, (v - H / 2) / f, np.ones_like(u, float)], -1)
    with np.errstate(divide="ignore"):
        z = -height / (rays @ n)  # n . (z ray) - height... plane n . p + height = 0
    depth = np.where((z > 0) & (z < 50), z, 0.0)
    wall = (u > 0.85 * W) & (v > H / 2)
    depth[wall] = 6.0 + 0.01 * (u[wall] - 0.85 * W)
    keep = rng.random(depth.shape) < 0.1  # sparse, as projected LiDAR
    depth = np.where(keep, depth * (1 + 0.003 * rng.standard_normal(depth.shape)), 0.0)
    plane = fit_ground_plane(depth.astype(np.float32), np.zeros(depth.shape, bool), K, BoxConfig(), rng)
    assume(plane is not None and np.degrees(np.arccos(min(1.0, -n[1]))) <= BoxConfig().ground_max_tilt)
    order = np.argsort(plane.support_xz[:, 1])
    for q in (0.1, 0.9):  # near and far where the road is seen (it must lie below the camera)
        x, zz = plane.support_xz[order[int(q * (len(order) - 1))]]
        want = -(height + n[0] * x + n[2] * zz) / n[1]
        assert plane.y_at(x, zz) == pytest.approx(want, abs=0.05)


def test_frame_ground_planes_skip_frames_without_road():
    from plot_train.perception.protocols import Instances

    depths = np.zeros((2, 40, 60), np.float32)
    inst = [Instances.empty(40, 60)] * 2
    assert frame_ground_planes(depths, inst, np.eye(3), BoxConfig(), seed=0) == {}


# ---------------------------------------------------------------------------------- config
@pytest.mark.parametrize("key,value,msg", [("completion", "always", "boxes.completion"),
                                           ("ground_max_tilt", 95.0, "boxes.ground_max_tilt"),
                                           ("ground_radius", 0.0, "boxes.ground_radius"),
                                           ("ground_min_support", 0, "boxes.ground_min_support")])
def test_bad_placement_fields_name_themselves(key, value, msg):
    with pytest.raises(ValueError, match=msg):
        PlotConfig.from_dict({key: value})


def test_placement_switches_off_give_the_old_fit():
    """Off, the fit is the pre-issue-14 one: centred on the points, the flat-axis rule."""
    dims, ry = (1.5, 1.6, 3.9), -np.pi / 2
    pts, _ = visible_face_cloud(np.array([-3.5, 1.65, 12.0]), dims, ry, keep=0.7, cut=(0,))
    cfg = dataclasses.replace(BoxConfig(size_priors={"Car": dims}, **EXACT), **OFF)
    box = fit_track_boxes({0: pts}, {0: ry}, "Car", cfg, pad_px=0.0, fy=1.0, ground=None)[0]
    centre = (pts.min(0) + pts.max(0)) / 2
    assert box.location[0] == pytest.approx(centre[0], abs=1e-6) and box.location[2] == pytest.approx(centre[2])
    assert box.dims[2] == pytest.approx(np.ptp(pts[:, 2]), abs=1e-6)  # ~2.7 > 0.6 * 3.9: not completed
    corners = box_corners(box.location[None], box.dims[None], np.array([box.ry]))[0]
    assert corners[:, 2].min() == pytest.approx(pts[:, 2].min(), abs=1e-6)


# ---------------------------------------------------------------------------------- whole labeler
def _car_ious(world, labels):
    """3D IoU of each visible ground-truth car with its best label, over the window's frames."""
    from plot_train.data.kitti.labels import objects_to_box7
    from plot_train.geometry.iou import iou_3d

    out = []
    for t in range(world.T):
        gt = objects_to_box7([o for o in world.gt_objects(t)[0] if o.type == "Car"])
        lab = objects_to_box7([o for o in labels.objects[t] if o.type == "Car"])
        if len(gt) and len(lab):
            out += list(iou_3d(gt, lab).max(1))
    return np.array(out)


def _crossing_scene():
    from tests.plot.plot_fakeworld import CAR, FakeObject, FakeWorld

    return FakeWorld([FakeObject("Car", CAR, (-10.0, 16.0), velocity=(1.2, 0.0), ry=0.0),  # crossing
                      FakeObject("Car", CAR, (8.0, 24.0), velocity=(-1.0, 0.0), ry=np.pi),  # crossing back
                      FakeObject("Car", CAR, (-4.0, 12.0), ry=0.0),  # parked across the road
                      FakeObject("Car", CAR, (3.0, 30.0), ry=np.pi / 2 + 0.6)])  # parked at an angle


@pytest.mark.parametrize("which", ["default", "crossing"])
def test_placement_brings_ray_cast_boxes_onto_the_truth(scene, which):
    """Exact depth and masks, so every box error is the fit's: parked, ahead, oncoming and crossing
    cars (headings not the ego's) all end within the truth; with the placement off they sit toward
    the camera (the visible part's centre)."""
    from plot_train.plot.pipeline import label_window

    world = scene if which == "default" else _crossing_scene()
    on = _car_ious(world, label_window(world.window(), world.perception(), PlotConfig()))
    off = _car_ious(world, label_window(world.window(), world.perception(), PlotConfig.from_dict(OFF)))
    on, off = on[on > 0], off[off > 0]  # matched cars (a car the labeler missed is not placement's)
    print(which, "median 3D IoU on / off:", np.median(on), np.median(off))
    assert len(on) >= 30 and len(on) >= len(off)
    assert np.median(on) > 0.9 and (on >= 0.7).mean() > 0.95
    assert np.median(on) > np.median(off) + 0.15
