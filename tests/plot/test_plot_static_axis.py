"""Static objects' length axis from one-face and partial clouds (issue 14): the trimmed L-shape fit,
the face rule, the creep cue and the ego tie-break, against exact ground truth."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.geometry.rotations import wrap_angle, yaw_to_matrix
from plot_train.plot.config import MotionConfig, PlotConfig
from plot_train.plot.motion import creep_heading, face_axis, lshape_fit, nearer_axis
from plot_train.plot.pipeline import label_window, static_axis
from tests.plot.plot_fakeworld import FakeObject, FakeWorld

OFF = {"motion": {"lshape_trim": 0.0, "face_axis": False, "axis_tie_cue": False, "creep_cue": False}}


def axis_error(a, b):
    """Angle (rad) between two axes, modulo pi."""
    return abs(wrap_angle(2 * (a - b))) / 2


def quarter_error(a, b):
    """Angle (rad) between two axes, modulo pi/2 (length and width not told apart)."""
    return abs(wrap_angle(4 * (a - b))) / 4


def visible_faces(length, width, ry, centre_xz, n, rng):
    """Points on the faces of a length x width rectangle (yaw ry, centre (x, z)) that a camera at the
    origin sees, uniform over the visible perimeter; y spread over a car's height (camera frame)."""
    R = yaw_to_matrix(ry)[[0, 2]][:, [0, 2]]  # object (x, z) -> camera (x, z)
    c = np.asarray(centre_xz, float)
    faces = []  # (start, end) in object coords, with the outward normal
    for sx, sz, nrm in ((1, None, (1, 0)), (-1, None, (-1, 0)), (None, 1, (0, 1)), (None, -1, (0, -1))):
        if sx is not None:
            a, b = np.array([sx * length / 2, -width / 2]), np.array([sx * length / 2, width / 2])
        else:
            a, b = np.array([-length / 2, sz * width / 2]), np.array([length / 2, sz * width / 2])
        mid = c + R @ ((a + b) / 2)
        if np.dot(R @ np.array(nrm, float), -mid) > 0:  # the face looks toward the camera
            faces.append((a, b))
    lens = np.array([np.linalg.norm(b - a) for a, b in faces])
    k = rng.choice(len(faces), n, p=lens / lens.sum())
    u = rng.random(n)[:, None]
    obj = np.array([faces[i][0] for i in k]) * (1 - u) + np.array([faces[i][1] for i in k]) * u
    xz = obj @ R.T + c
    return np.column_stack([xz[:, 0], rng.uniform(0.2, 1.6, n), xz[:, 1]]), len(faces)


@settings(max_examples=80, deadline=None)
@given(ry=st.floats(-np.pi, np.pi), length=st.floats(3.5, 5.0), width=st.floats(1.5, 2.0),
       dist=st.floats(8, 30), bearing=st.floats(-0.6, 0.6), sigma=st.floats(0.0, 0.04),
       stray=st.floats(0.0, 0.04), seed=st.integers(0, 10_000))
def test_lshape_fit_recovers_the_yaw_of_visible_l_faces_with_stray_points(ry, length, width, dist, bearing, sigma,
                                                                           stray, seed):
    rng = np.random.default_rng(seed)
    centre = (dist * np.sin(bearing), dist * np.cos(bearing))
    pts, n_faces = visible_faces(length, width, ry, centre, 600, rng)
    pts[:, [0, 2]] += rng.normal(0, sigma, (len(pts), 2))
    k = int(stray * len(pts))  # stray returns (mask bleeding, ground, a neighbour) around the object
    pts[:k, [0, 2]] = np.asarray(centre) + rng.uniform(-3.5, 3.5, (k, 2))
    fit = lshape_fit(pts, trim=5.0)
    assert quarter_error(fit.ry, ry) < np.radians(3)
    if n_faces == 2:  # a corner view: both faces whole, the side longer than the back
        assert axis_error(fit.ry, ry) < np.radians(3)
        assert fit.length > fit.width


def test_min_max_rectangle_collapses_on_stray_points_the_trimmed_one_does_not():
    # issue 14's diagnosis: one stray point pushes a min / max side off the cloud, so no axis hugs
    # the L any more; over seeded clouds with 3 % strays the trimmed fit keeps the axis and its score
    errs = {0.0: [], 5.0: []}
    on_sides = {0.0: [], 5.0: []}
    for seed in range(20):
        rng = np.random.default_rng(seed)
        ry = rng.uniform(-np.pi, np.pi)
        pts, _ = visible_faces(4.5, 1.8, ry, (2.0, 15.0), 600, rng)
        pts[:18, [0, 2]] = np.array([2.0, 15.0]) + rng.uniform(-4, 4, (18, 2))
        for trim in errs:
            fit = lshape_fit(pts, trim=trim)
            errs[trim].append(quarter_error(fit.ry, ry))
            on_sides[trim].append(fit.on_sides)
    assert np.median(on_sides[0.0]) < 0.5 < np.median(on_sides[5.0])  # "auto" would drop min / max to PCA
    assert np.max(errs[5.0]) < np.radians(2)
    assert lshape_fit(pts, trim=0.0) == lshape_fit(pts)  # trim 0 is the min / max rectangle
    with pytest.raises(ValueError, match="trim"):
        lshape_fit(pts, trim=50.0)


@settings(max_examples=60, deadline=None)
@given(ry=st.floats(-np.pi, np.pi), width=st.floats(1.4, 1.9), depth=st.floats(0.02, 0.3),
       seed=st.integers(0, 10_000))
def test_face_rule_a_thin_face_gives_its_normal(ry, width, depth, seed):
    # a back face (width x depth, the face line across the heading ry) at any yaw: the length axis is ry
    rng = np.random.default_rng(seed)
    obj = np.column_stack([rng.uniform(-depth / 2, depth / 2, 400), rng.uniform(0.2, 1.6, 400),
                           rng.uniform(-width / 2, width / 2, 400)])
    pts = obj @ yaw_to_matrix(ry).T + [1.0, 0.0, 12.0]
    face_line = lshape_fit(pts, trim=5.0).ry  # the fit's longer side is the face itself
    got, kind = face_axis(pts, face_line, max_width=2.0, max_depth_ratio=0.5)
    assert kind == "face"
    assert axis_error(got, ry) < np.radians(3)


@settings(max_examples=60, deadline=None)
@given(ry=st.floats(-np.pi, np.pi), length=st.floats(2.5, 5.0), seed=st.integers(0, 10_000),
       given_normal=st.booleans())
def test_face_rule_a_side_longer_than_a_car_is_the_length(ry, length, seed, given_normal):
    # a side face seen alone (a parked car side-on, a crossing car): its own line, whichever axis came in
    rng = np.random.default_rng(seed)
    obj = np.column_stack([rng.uniform(-length / 2, length / 2, 400), rng.uniform(0.2, 1.6, 400),
                           rng.normal(0, 0.03, 400)])
    pts = obj @ yaw_to_matrix(ry).T + [-2.0, 0.0, 15.0]
    start = ry + np.pi / 2 if given_normal else ry
    got, kind = face_axis(pts, start, max_width=2.0, max_depth_ratio=0.5)
    assert kind == "clear"
    assert axis_error(got, ry) < np.radians(3)


def test_face_rule_leaves_a_compact_cloud_to_the_cues():
    rng = np.random.default_rng(0)
    blob = np.column_stack([rng.uniform(-0.6, 0.6, 300), rng.uniform(0.2, 1.6, 300), 20 + rng.uniform(-0.5, 0.5, 300)])
    got, kind = face_axis(blob, 0.1, max_width=2.0, max_depth_ratio=0.5)
    assert kind == "ambiguous" and got == pytest.approx(0.1)
    assert face_axis(blob[:2], 0.1, 2.0, 0.5) == (pytest.approx(0.1), "ambiguous")


@settings(max_examples=60, deadline=None)
@given(ry=st.floats(-1.5, 1.5), cue=st.floats(-np.pi, np.pi))
def test_nearer_axis_only_chooses_between_the_two_axes(ry, cue):
    got = nearer_axis(ry, cue)
    assert min(axis_error(got, ry), axis_error(got, ry + np.pi / 2)) < 1e-9
    assert axis_error(got, cue) <= np.pi / 4 + 1e-9


def test_static_axis_never_lets_the_ego_override_a_clear_side_or_a_face():
    motion = MotionConfig()
    rng = np.random.default_rng(1)
    ego = -np.pi / 2  # the ego drives along +z (reference camera = this camera)
    cam = np.eye(4)
    # a car crossing in front, side-on (length along x): the ego's axis is the other one
    side = np.column_stack([rng.uniform(-2, 2, 400), rng.uniform(0.2, 1.6, 400), 14 + rng.normal(0, 0.03, 400)])
    stats = {}
    assert axis_error(static_axis(side, 0.0, "Car", cam, motion, None, ego, stats)[0], 0.0) < np.radians(2)
    # a car crossing seen end-on: its front face runs along z, so its normal (the heading) is along x
    front = np.column_stack([rng.normal(0, 0.05, 400), rng.uniform(0.2, 1.6, 400), 14 + rng.uniform(-0.8, 0.8, 400)])
    assert axis_error(static_axis(front, -np.pi / 2, "Car", cam, motion, None, ego, stats)[0], 0.0) < np.radians(2)
    # a compact blob: the geometry cannot tell, the ego picks the axis nearer its travel
    blob = np.column_stack([rng.uniform(-0.6, 0.6, 300), rng.uniform(0.2, 1.6, 300), 20 + rng.uniform(-0.5, 0.5, 300)])
    assert axis_error(static_axis(blob, 0.05, "Car", cam, motion, None, ego, stats)[0], ego) < np.radians(5)
    # ... or its own creep where it creeps (here along x)
    assert axis_error(static_axis(blob, 0.05, "Car", cam, motion, 0.0, ego, stats)[0], 0.0) < np.radians(5)
    assert stats == {"static_axis_clear": 1, "static_axis_face": 1, "static_axis_ambiguous": 2}
    # classes without a width, and the switch off, keep the axis they were given
    assert static_axis(blob, 0.05, "Pedestrian", cam, motion, None, ego, {}) == (0.05, None)
    off = MotionConfig(face_axis=False)
    assert static_axis(front, -np.pi / 2, "Car", cam, off, None, ego, {}) == (-np.pi / 2, None)


@settings(max_examples=40, deadline=None)
@given(heading=st.floats(-np.pi, np.pi), dist=st.floats(0.8, 1.9), noise=st.floats(0.0, 0.03),
       seed=st.integers(0, 10_000))
def test_creep_heading_of_a_slow_steady_displacement(heading, dist, noise, seed):
    rng = np.random.default_rng(seed)
    d = np.array([np.cos(heading), -np.sin(heading)])  # KITTI: heading ry points along (cos, -sin) in x-z
    world = {t: np.array([3 + d[0] * dist * t / 19, 1.6, 20 + d[1] * dist * t / 19]) + rng.normal(0, noise, 3)
             for t in range(20)}
    got = creep_heading(world, 0.5, 0.9)
    assert got is not None and abs(wrap_angle(got - heading)) < np.radians(8)


def test_creep_heading_abstains_on_jitter_back_and_forth_and_too_little():
    rng = np.random.default_rng(0)
    jitter = {t: np.array([3.0, 1.6, 20.0]) + rng.normal(0, 0.15, 3) for t in range(20)}
    assert creep_heading(jitter, 0.5, 0.9) is None
    back_forth = {t: np.array([3.0, 1.6, 20 + 1.5 * np.sin(t / 19 * 2 * np.pi)]) for t in range(20)}
    assert creep_heading(back_forth, 0.5, 0.9) is None
    short = {t: np.array([3.0, 1.6, 20 + 0.3 * t / 19]) for t in range(20)}
    assert creep_heading(short, 0.5, 0.9) is None
    assert creep_heading({0: np.zeros(3), 1: np.ones(3)}, 0.5, 0.9) is None


# ---------------------------------------------------------------------------------- in the labeler
VAN = (1.9, 1.8, 4.6)  # taller than the camera (1.65 m): no roof in view, a car ahead shows its back alone


@pytest.fixture(scope="module")
def heading_scene():
    """A camera at 1 m / frame passing static objects whose heading is hard for a cloud's spread."""
    objs = [
        FakeObject("Car", VAN, (0.0, 30.0), ry=-np.pi / 2),  # straight ahead: one back face
        # creeps toward the camera, 1.8 m in the window (under moving_displacement: static); close
        # enough that its registrations leave the ego-motion (FusionConfig.ego_relative_gate)
        FakeObject("Car", VAN, (-3.2, 20.0), velocity=(0.0, -0.16), ry=np.pi / 2),
        FakeObject("Car", VAN, (4.0, 34.0), ry=0.0),  # crosswise in front (a crossing car at a stop)
        FakeObject("Car", VAN, (6.5, 20.0), ry=-np.pi / 4),  # parked at 45 deg
    ]
    return FakeWorld(objs, T=12, width=480, height=160)


def _heading_errors(world, config):
    """Per world object, heading errors (rad, camera frames) of the nearest label within 2.5 m of it (a box
    on the wrong axis sits off its object: it is fitted to the cloud along that axis)."""
    lab = label_window(world.window(), world.perception(), config)
    errs: dict[int, list[float]] = {}
    for t in range(world.T):
        gt, ids = world.gt_objects(t)
        for g, i in zip(gt, ids):
            d = [np.hypot(*(o.location - g.location)[[0, 2]]) for o in lab.objects[t]]
            if d and min(d) < 2.5:
                k = int(np.argmin(d))
                assert lab.motion[t][k] == "static"
                errs.setdefault(i, []).append(abs(wrap_angle(lab.objects[t][k].ry - g.ry)))
    return {i: float(np.median(v)) for i, v in errs.items()}


def test_static_headings_of_one_face_creeping_and_crossing_objects(heading_scene):
    on = _heading_errors(heading_scene, PlotConfig())
    off = _heading_errors(heading_scene, PlotConfig().updated(OFF))
    print("median heading error (deg), on:", {i: round(np.degrees(e), 1) for i, e in on.items()},
          "off:", {i: round(np.degrees(e), 1) for i, e in off.items()})
    assert set(on) == set(range(4)) and set(off) == set(on)
    assert on[0] < np.radians(3) and off[0] > np.radians(60)  # a back face alone: its spread is across the heading
    assert on[1] < np.radians(5) and off[1] > np.radians(150)  # creeping toward the camera: the ego rule turns it
    # the crosswise car (its axis: the flip of a car across the ego's travel is a coin toss for the
    # ego rule) and the car parked at 45 deg are right without the mechanisms and stay right with them
    for errs in (on, off):
        assert axis_error(errs[2], 0.0) < np.radians(3)
        assert errs[3] < np.radians(3)


# ---------------------------------------------------------------------------------- config
@pytest.mark.parametrize("field,value", [("lshape_trim", 50.0), ("lshape_trim", -1.0), ("face_max_depth_ratio", 0.0),
                                         ("creep_min_displacement", 0.0), ("creep_min_consistency", 1.5),
                                         ("face_max_width", {"Car": 0.0})])
def test_bad_static_axis_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"motion.{field}"):
        PlotConfig.from_dict({field: value}, source="exp.yaml")


def test_static_axis_fields_round_trip_flat_and_sectioned():
    import json

    cfg = PlotConfig.from_dict({"motion": {"face_max_width": {"Car": 2.2, "Truck": 2.7}, "lshape_trim": 3.0,
                                           "creep_cue": False}})
    assert cfg.motion.face_max_width == {"Car": 2.2, "Truck": 2.7}
    flat = json.loads(json.dumps(cfg.to_dict()))
    assert flat["face_max_width"] == {"Car": 2.2, "Truck": 2.7} and flat["lshape_trim"] == 3.0
    assert PlotConfig.from_dict(flat) == cfg == PlotConfig.from_dict(cfg.to_section_dict())


def test_shape_cue_waits_for_a_side_in_view():
    # a back face whose top edge slopes through its depth (a tailgate seen slightly from above): the
    # height profile along its normal has contrast, so car_rear_score would decide on it; it has
    # no length in view (no hood, no roof), so with the face rule the traffic / ego rule decides
    from plot_train.plot.pipeline import static_heading

    rng = np.random.default_rng(3)
    depth = rng.uniform(0, 0.3, 1500)
    face = np.column_stack([rng.uniform(-0.8, 0.8, 1500), -rng.uniform(0, 1, 1500) * (0.4 + 3 * depth),
                            15 + depth])
    from plot_train.plot.motion import car_rear_score

    motion = MotionConfig(static_shape_cue=True)
    assert abs(car_rear_score(face, -np.pi / 2)) > motion.shape_cue_margin  # along the normal: a "decision"
    stats = {}
    on = static_heading(face, "Car", np.eye(4), motion, [], -np.pi / 2, stats)
    assert "static_heading_by_shape" not in stats and stats["static_axis_face"] == 1
    assert abs(wrap_angle(on + np.pi / 2)) < np.radians(3)  # the face's normal, toward the ego's travel
