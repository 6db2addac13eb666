"""Ground plane by RANSAC with an orientation prior: recovered under clutter above it; refused outside the prior."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.geometry.plane import fit_ground_plane


def _ground_scene(seed, tilt_deg, height, n_ground=120, n_clutter=200, noise=0.02):
    """Points on a plane tilted ``tilt_deg`` from the camera's down axis ``height`` m below it, plus
    more clutter (cars, walls) above it than points on it."""
    rng = np.random.default_rng(seed)
    a = np.radians(tilt_deg)
    az = rng.uniform(0, 2 * np.pi)
    normal = np.array([np.sin(a) * np.cos(az), np.cos(a), np.sin(a) * np.sin(az)])
    e1 = np.cross(normal, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    uv = rng.uniform([-8, 3], [8, 40], (n_ground, 2))
    ground = normal * height + uv[:, :1] * e1 + uv[:, 1:] * e2 + rng.normal(0, noise, (n_ground, 1)) * normal
    lift = rng.uniform(0.4, 3.0, n_clutter)  # metres above the plane
    uvc = rng.uniform([-8, 3], [8, 40], (n_clutter, 2))
    clutter = normal * (height - lift[:, None]) + uvc[:, :1] * e1 + uvc[:, 1:] * e2
    return np.concatenate([ground, clutter]), normal, n_ground


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 20.0), st.floats(0.8, 3.0))
def test_the_ground_is_found_under_more_clutter_than_ground(seed, tilt_deg, height):
    pts, normal, n_ground = _ground_scene(seed, tilt_deg, height)
    plane = fit_ground_plane(pts, band=0.1, seed=seed)
    assert plane.ok, plane.reason
    assert np.degrees(np.arccos(min(1.0, plane.normal @ normal))) < 2.0
    assert abs(plane.height - height) < 0.05
    assert plane.inliers[:n_ground].mean() > 0.95 and not plane.inliers[n_ground:].any()
    assert np.abs(plane.distance(pts[:n_ground])).max() < 0.1


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.floats(45.0, 90.0))
def test_a_plane_outside_the_prior_is_not_ground(seed, tilt_deg):
    """A wall or a steep slope is not taken for the ground: at most a strip of it (a slab within the
    prior crossing it) fits, never most of it."""
    pts, _, n_ground = _ground_scene(seed, tilt_deg, 1.6, n_clutter=0)
    plane = fit_ground_plane(pts, band=0.1, max_tilt_deg=30.0, seed=seed)
    assert (not plane.ok and plane.reason) or plane.inliers.mean() < 0.25
    assert np.degrees(np.arccos(min(1.0, plane.normal @ [0.0, 1.0, 0.0]))) <= 30.0 + 1e-6 or not plane.ok


def test_degenerate_input_is_a_value_not_an_error():
    assert not fit_ground_plane(np.zeros((2, 3))).ok
    assert not fit_ground_plane(np.full((10, 3), np.nan)).ok
    assert not fit_ground_plane(np.zeros((0, 3))).ok
    same = fit_ground_plane(np.tile([0.0, 1.6, 5.0], (20, 1)))  # one point repeated: no plane
    assert not same.ok
