"""Static cars' headings from their shape (``car_rear_score``, ``static_shape_cue``), against truth.

The synthetic world's car meshes (body, tapered cabin behind the centre, wheels) give the exact
heading; the fake world's box-shaped cars are symmetric, so the cue must abstain on them.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.data.synthetic.shapes import car_mesh
from plot_train.geometry.rotations import wrap_angle, yaw_to_matrix
from plot_train.perception.registry import build_perception
from plot_train.plot.config import PlotConfig, preset
from plot_train.plot.motion import car_rear_score
from plot_train.plot.pipeline import label_window

MARGIN = PlotConfig().motion.shape_cue_margin


def surface_points(vertices, faces, n, rng):
    """``n`` points spread uniformly over the triangles' area."""
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    k = rng.choice(len(tri), size=n, p=area / area.sum())
    a, b = rng.random((2, n, 1))
    flip = (a + b) > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    return tri[k, 0] + a * (tri[k, 1] - tri[k, 0]) + b * (tri[k, 2] - tri[k, 0])


def car_cloud(dims, style, ry, location, side, sigma, n, seed):
    """A drive-by view of a synthetic car in a camera frame: its near long side and its top."""
    rng = np.random.default_rng(seed)
    mesh = car_mesh(dims, (0.6, 0.1, 0.1), style=style)
    pts = surface_points(mesh.vertices, mesh.faces, 4 * n, rng)
    pts = pts[pts[:, 2] * side > -0.1 * dims[1]][:n]  # object z: across the width; keep one side
    pts = pts + rng.normal(0.0, sigma, pts.shape)
    return pts @ yaw_to_matrix(ry).T + np.asarray(location)


@settings(max_examples=60, deadline=None)
@given(ry=st.floats(-np.pi, np.pi), style=st.integers(0, 2), side=st.sampled_from([-1, 1]),
       h=st.floats(1.3, 1.75), w=st.floats(1.45, 1.8), length=st.floats(3.3, 4.7),
       x=st.floats(-8, 8), z=st.floats(5, 40), sigma=st.floats(0.0, 0.04), seed=st.integers(0, 1000))
def test_car_rear_score_points_at_the_back_of_a_car(ry, style, side, h, w, length, x, z, sigma, seed):
    cloud = car_cloud((h, w, length), style, ry, (x, 1.65, z), side, sigma, 1500, seed)
    assert car_rear_score(cloud, ry) < -MARGIN  # the ry end is the front
    assert car_rear_score(cloud, wrap_angle(ry + np.pi)) > MARGIN


@settings(max_examples=30, deadline=None)
@given(ry=st.floats(-np.pi, np.pi), seed=st.integers(0, 1000))
def test_car_rear_score_abstains_on_a_box(ry, seed):
    rng = np.random.default_rng(seed)
    h, w, length = 1.5, 1.6, 3.9
    box = rng.uniform([-length / 2, -h, -w / 2], [length / 2, 0.0, w / 2], (1500, 3))
    face = rng.integers(0, 3, 1500)  # push each point onto one of three faces: ends, side, top
    box[face == 0, 0] = np.sign(box[face == 0, 0]) * length / 2
    box[face == 1, 2] = -w / 2
    box[face == 2, 1] = -h
    cloud = box @ yaw_to_matrix(ry).T + np.array([2.0, 1.65, 20.0])
    assert abs(car_rear_score(cloud, ry)) < MARGIN


def test_car_rear_score_is_zero_without_points():
    assert car_rear_score(np.zeros((5, 3)), 0.3) == 0.0
    assert car_rear_score(np.zeros((0, 3)), 0.3) == 0.0


def test_car_rear_score_is_finite_on_degenerate_clouds():
    rng = np.random.default_rng(0)
    flat = np.c_[rng.uniform(-2, 2, 500), np.full(500, 1.65), rng.uniform(19, 21, 500)]  # one height
    assert car_rear_score(flat, 0.0) == 0.0
    spike = flat.copy()
    spike[:5, 1] = 0.2  # a few tall points in one end bin: the profile range is all that bin
    assert np.isfinite(car_rear_score(spike, 0.0))
    car = car_cloud((1.5, 1.6, 3.9), 0, 0.4, (2.0, 1.65, 20.0), 1, 0.01, 1500, 0)
    with_nan = car.copy()
    with_nan[::50] = np.nan  # dropped, not spread through the percentiles
    assert car_rear_score(with_nan, 0.4) == pytest.approx(car_rear_score(car[np.isfinite(with_nan).all(1)], 0.4))
    assert car_rear_score(with_nan, 0.4) < -MARGIN
    assert car_rear_score(car, float("nan")) == 0.0


def test_shape_cue_abstains_on_box_cars(scene):
    plain = label_window(scene.window(), scene.perception())
    cue = label_window(scene.window(), scene.perception(), preset("shape_cue"))
    assert cue.stats.get("static_heading_by_shape", 0) == 0
    assert [[o.ry for o in f] for f in cue.objects] == [[o.ry for o in f] for f in plain.objects]


@pytest.fixture(scope="module")
def car_world(tmp_path_factory):
    from plot_train.cli import main as cli

    out = tmp_path_factory.mktemp("heading") / "world"
    assert cli(["synth", "--out", str(out), "--sequences", "4", "--frames", "20", "--seed", "202",
                "--resolution", "621", "188", "--objects", "14", "--scene", "classic"]) == 0
    return out


def static_heading_errors(world, config):
    """Heading errors (rad) of PLOT's static Car labels within 1.5 m of a parked car of the truth, and
    the (sequence, truth id) of each."""
    from plot_train.data.synthetic.loader import list_sequences, load_truth, sequence_windows

    perception = build_perception(segmenter="sim", depth="sim", tracker="sim", world=world,
                                  segmenter_options={"preset": "clean"}, depth_options={"preset": "clean"},
                                  tracker_options={"preset": "clean"})
    errors, cars_matched = [], []
    for s in list_sequences(world):
        truth = load_truth(world, s)
        parked = {int(t) for t, m in zip(truth.track_ids, truth.moving) if not m}
        for w in sequence_windows(world, s, config.window):
            labels = label_window(w, perception, config)
            for t, objs, motion in zip(w.frame_ids, labels.objects, labels.motion):
                cars = [(tid, o) for tid, o in truth.labels.get(t, []) if o.type == "Car" and int(tid) in parked]
                for o, state in zip(objs, motion):
                    d = [np.hypot(*(g.location - o.location)[[0, 2]]) for _, g in cars]
                    if o.type == "Car" and state == "static" and d and min(d) < 1.5:
                        tid, g = cars[int(np.argmin(d))]
                        errors.append(abs(wrap_angle(o.ry - g.ry)))
                        cars_matched.append((s, int(tid)))
    return np.array(errors), cars_matched


def test_shape_cue_turns_flipped_parked_cars_around(car_world):
    plain, cars = static_heading_errors(car_world, PlotConfig())
    cue, cars_cue = static_heading_errors(car_world, PlotConfig().replace(static_shape_cue=True))
    assert cars_cue == cars  # the cue only turns boxes: the same labels are matched
    assert len(set(cars)) >= 5, f"too few parked cars matched for a finding: {sorted(set(cars))}"
    flipped = np.radians(150)
    print(f"flipped: traffic rule {np.mean(plain > flipped):.1%}, shape cue {np.mean(cue > flipped):.1%}")
    assert np.mean(plain > flipped) > 0.15  # parked cars facing either way: the traffic rule alone fails
    # 37 % -> 15 % on this small world (4 x 20 frames, 2026-12-14); tools/bench_static_heading.py: 38 % -> 6 %.
    # With the face rule (motion.face_axis, issue 14) 149 instead of 124 labels lie within 1.5 m of their
    # parked car (one-face clouds whose axis was 90 deg off): 44 % -> 13 % (2026-12-17); the cue reads
    # only clouds with a side in view, on a face or a blob it decided on noise (29 %).
    assert np.mean(cue > flipped) < 0.5 * np.mean(plain > flipped)
