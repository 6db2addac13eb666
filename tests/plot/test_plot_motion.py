"""Object motion and yaw conventions (Eq. 5-7)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.geometry.rotations import yaw_to_matrix
from plot_train.plot import _geom as G
from plot_train.plot.motion import (
    lshape_yaw,
    resolve_flip,
    robust_endpoint_displacement,
    trajectory_yaw_world,
    yaw_camera_to_world,
    yaw_world_to_camera,
)
from plot_train.plot.pipeline import label_window


def _ang(a, b):
    return abs(G.wrap_angle(a - b))


def test_convention_direction_to_ry():
    # KITTI: ry = 0 heads along +x; a car driving away (+z) has ry = -pi/2; toward the camera +pi/2
    assert _ang(G.direction_to_ry(1, 0), 0.0) < 1e-12
    assert _ang(G.direction_to_ry(0, 1), -np.pi / 2) < 1e-12
    assert _ang(G.direction_to_ry(0, -1), np.pi / 2) < 1e-12
    # the heading of yaw ry in the x-z plane is (cos ry, -sin ry)
    for ry in np.linspace(-3, 3, 13):
        assert _ang(G.direction_to_ry(np.cos(ry), -np.sin(ry)), ry) < 1e-9


@settings(max_examples=40, deadline=None)
@given(st.floats(-3.1, 3.1), st.floats(-1.0, 1.0))
def test_convention_eq7_round_trip_and_camera_yaw(theta, cam_yaw):
    # camera t rotated by cam_yaw about y relative to the reference: an object of world yaw theta
    # has yaw theta - cam_yaw in camera t (both rotate about the same axis)
    P = np.eye(4)
    P[:3, :3] = yaw_to_matrix(cam_yaw)
    t_yaw = yaw_world_to_camera(theta, P)
    assert _ang(t_yaw, theta - cam_yaw) < 1e-9
    assert _ang(yaw_camera_to_world(t_yaw, P), theta) < 1e-9


def test_trajectory_yaw_and_displacement():
    world = {t: np.array([0.5 * t, 1.6, 10 + t]) for t in range(10)}  # heading (0.5, 1) in x-z
    yw = trajectory_yaw_world(world, 3)
    assert all(_ang(v, -np.arctan2(1.0, 0.5)) < 1e-9 for v in yw.values())
    assert abs(robust_endpoint_displacement(world, k=1) - np.hypot(4.5, 9)) < 1e-9


def test_resolve_flip_picks_the_nearer_heading():
    assert _ang(resolve_flip(np.pi / 2, -np.pi / 2 + 0.2), -np.pi / 2) < 1e-9
    assert _ang(resolve_flip(0.3, 0.0), 0.3) < 1e-9


@settings(max_examples=25, deadline=None)
@given(st.floats(-1.5, 1.5), st.floats(0.3, 1.0))
def test_lshape_yaw_of_an_l_shaped_cloud(ry, seen):
    # a car's back face (1.6 m) and part of one side (seen * 3.9 m), as a parked car is seen
    rng = np.random.default_rng(0)
    back = np.column_stack([np.full(200, -1.95), rng.uniform(-1.5, 0, 200), rng.uniform(-0.8, 0.8, 200)])
    side = np.column_stack([rng.uniform(-1.95, -1.95 + seen * 3.9, 400), rng.uniform(-1.5, 0, 400),
                            np.full(400, 0.8)])
    pts = np.concatenate([back, side]) @ yaw_to_matrix(ry).T + [2, 1.6, 15]
    est = lshape_yaw(pts)
    if seen * 3.9 > 1.8:  # the side is the longer arm: the length axis is recovered
        assert abs(G.wrap_angle(2 * (est - ry))) / 2 < np.radians(3)


def test_yaw_of_moving_cars_in_a_turning_window(turning_scene):
    w = turning_scene
    lab = label_window(w.window(), w.perception())
    errs = []
    for t in range(w.T):
        gt, ids = w.gt_objects(t)
        for g, i in zip(gt, ids):
            if w.objects[i].velocity == (0.0, 0.0) or w.objects[i].cls != "Car":
                continue
            d = [np.linalg.norm(o.location - g.location) for o in lab.objects[t]]
            if d and min(d) < 2.0:
                k = int(np.argmin(d))
                assert lab.motion[t][k] == "moving"
                errs.append(_ang(lab.objects[t][k].ry, g.ry))
    print("moving-car yaw errors (deg):", np.degrees(errs).round(2))
    assert len(errs) >= 15
    assert np.degrees(np.median(errs)) < 3 and np.degrees(max(errs)) < 10
