"""The fused object placed in every frame of its window (issue 14 item 3, bullet 3; plot/projection.py).

Against the ray-cast fake world's exact boxes (tests/plot/plot_fakeworld.py, 832 x 256 px, f = 480):
- a parked car that the detector sees only in frames 4-9 of 14 but that stays in the image: with
  ``boxes.project_fused`` every other frame gets a ``projected`` box within CENTRE_TOL m, YAW_TOL
  deg, 3D IoU >= IOU_MIN and 2D box within BOX_TOL px of the truth (the fitted boxes of frames 4-9
  measure 0.07 m, 0 deg, IoU 0.89, 2-4 px on the left edge: the projected ones are as good, since
  they are the same box moved by the camera motion); with it off those frames have no box;
- a parked car the camera passes, detected in frames 0-4, leaving the image on the left: the
  projected boxes' ``truncated`` field matches the truth's (1 - clipped / full area of the projected
  corners, TRUNC_TOL), and no box is written once less than half of its 2D box is in the image;
- a moving car's boxes between two boxed frames interpolate its true constant-velocity motion
  exactly; none are invented before its first or after its last box (no extrapolation); a static
  object is placed only as far as its observed drift allows (``boxes.projected_max_drift``);
- the labelable / depth-occlusion rules on hand-made cases.
"""

from __future__ import annotations

import numpy as np
import pytest

from plot_train.data.kitti.labels import objects_to_box7
from plot_train.geometry.boxes import box2d_from_corners, box_corners
from plot_train.geometry.iou import iou_3d
from plot_train.perception.protocols import Instances, Perception
from plot_train.plot.boxes import FrameBox
from plot_train.plot.config import PlotConfig
from plot_train.plot.pipeline import label_window
from plot_train.plot.projection import labelable, occlusion_level, place_moving, place_static, seen_share
from tests.plot.plot_fakeworld import CAR, FakeObject, FakeSegmenter, FakeWorld

CENTRE_TOL = 0.15
YAW_TOL = 1.0
IOU_MIN = 0.8
BOX_TOL = 5.0
TRUNC_TOL = 0.05


class _SeenIn(FakeSegmenter):
    """The fake segmenter, with object ``target`` detected only in ``frames``."""

    def __init__(self, world: FakeWorld, target: int, frames: set[int]):
        super().__init__(world)
        self.target, self.frames = target, frames

    def segment(self, frame, prompts) -> Instances:
        inst = super().segment(frame, prompts)
        if frame.key[1] in self.frames:
            return inst
        keep = [k for k, g in enumerate(inst.gt_ids) if g != self.target]
        out = Instances(inst.masks[keep], [inst.classes[k] for k in keep], inst.scores[keep])
        out.gt_ids = [inst.gt_ids[k] for k in keep]
        return out


def _label(world: FakeWorld, target: int, frames: set[int], on: bool):
    base = world.perception()
    perception = Perception(_SeenIn(world, target, frames), base.depth, base.tracker)
    return label_window(world.window(), perception, PlotConfig().replace(project_fused=on))


def _match(world: FakeWorld, lab, t: int, target: int):
    """(truth, label, flags) of ``target`` in frame t: the label nearest the truth (within 2 m), or None."""
    gt, ids = world.gt_objects(t, min_pixels=1)
    if target not in ids:
        return None
    g = gt[ids.index(target)]
    best = min(zip(lab.objects[t], lab.flags[t]), default=None,
               key=lambda of: np.linalg.norm(of[0].location - g.location))
    if best is None or np.linalg.norm(best[0].location - g.location) > 2.0:
        return g, None, None
    return g, best[0], best[1]


@pytest.fixture(scope="module")
def missed_world():
    return FakeWorld([FakeObject("Car", CAR, (-3.5, 30.0), ry=-np.pi / 2),
                      FakeObject("Car", CAR, (3.8, 22.0), ry=np.pi / 2)], T=14, width=832, height=256, f=480.0)


def test_missed_static_car_is_projected_into_every_frame(missed_world):
    w = missed_world
    on, off = _label(w, 0, set(range(4, 10)), True), _label(w, 0, set(range(4, 10)), False)
    for t in range(14):
        g, o, flags = _match(w, on, t, 0)
        assert o is not None, f"frame {t}: no box"
        assert ("projected" in flags) == (t not in range(4, 10)), (t, flags)
        g7, o7 = objects_to_box7([g]), objects_to_box7([o])
        assert np.linalg.norm(o7[0, :3] - g7[0, :3]) < CENTRE_TOL, t
        assert abs(np.degrees(np.angle(np.exp(1j * (o7[0, 6] - g7[0, 6]))))) < YAW_TOL, t
        assert iou_3d(g7, o7)[0, 0] >= IOU_MIN, t
        np.testing.assert_allclose(o.bbox, g.bbox, atol=BOX_TOL, err_msg=f"frame {t}")
        assert o.occluded == 0 and o.truncated == 0.0
        _, o_off, _ = _match(w, off, t, 0)
        assert (o_off is None) == (t not in range(4, 10)), t


def _truth_truncation(g, w: FakeWorld) -> tuple[float, float]:
    """(truncation, share in the image) of a true box: 1 - clipped / full area of its projected corners."""
    c = box_corners(g.location[None], g.dims[None], np.array([g.ry]))[0]
    uv = c[:, :2] / c[:, 2:3] * w.f + w.K[:2, 2]
    lo, hi = uv.min(0), uv.max(0)
    clip = box2d_from_corners(c[None], w.K, w.width, w.height)[0]
    share = (clip[2] - clip[0]) * (clip[3] - clip[1]) / float(np.prod(hi - lo))
    return 1.0 - share, share


def test_projected_boxes_leaving_the_image_are_truncated_honestly():
    w = FakeWorld([FakeObject("Car", CAR, (-3.2, 16.0), ry=-np.pi / 2)], T=14, width=832, height=256, f=480.0)
    lab = _label(w, 0, set(range(0, 6)), True)
    projected = 0
    for t in range(6, 14):
        m = _match(w, lab, t, 0)
        g, o = (m[0], m[1]) if m else (None, None)
        if g is None or (g.location[2] - g.dims[2] / 2) <= 0.2:
            assert o is None  # behind or beside the camera: nothing to label
            continue
        trunc, share = _truth_truncation(g, w)
        if o is None:
            assert share < 0.55, f"frame {t}: {share:.2f} of the box in the image, but no box"
            continue
        projected += 1
        assert "projected" in m[2]
        assert share >= 0.45 and o.truncated == pytest.approx(trunc, abs=TRUNC_TOL), (t, o.truncated, trunc)
    assert projected >= 2


def _box(x: float, z: float, ry: float) -> FrameBox:
    return FrameBox(np.array([x, 1.65, z]), np.array(CAR), ry, [])


def test_moving_object_is_interpolated_between_its_boxes_never_extrapolated():
    """Camera 1 m / frame forward; a car driving +x at 0.8 m / frame (world), boxed at frames 2 and 6
    of 9. Frames 3-5 get exactly its true pose; 0-1 and 7-8 nothing."""
    T = 9
    cam = np.tile(np.eye(4), (T, 1, 1))
    cam[:, 2, 3] = np.arange(T) * 1.0
    world = {t: np.array([-4.0 + 0.8 * t, 1.65, 20.0]) for t in range(T)}
    in_cam = {t: world[t] - cam[t, :3, 3] for t in range(T)}
    boxes = {t: _box(in_cam[t][0], in_cam[t][2], 0.0) for t in (2, 6)}
    clouds = {t: in_cam[t][None] + np.array([[0.0, -0.5, 0.0]]) for t in (2, 6)}
    out = place_moving(boxes, clouds, cam, np.ones(T, bool))
    assert sorted(out) == [3, 4, 5]
    for t, placed in out.items():
        np.testing.assert_allclose(placed.box.location, in_cam[t], atol=1e-9)
        assert placed.box.ry == pytest.approx(0.0, abs=1e-12)
        np.testing.assert_allclose(placed.cloud, in_cam[t][None] + [[0.0, -0.5, 0.0]], atol=1e-9)
    # a frame without registered camera motion is skipped, for static objects too
    ok = np.ones(T, bool)
    ok[4] = False
    assert sorted(place_moving(boxes, clouds, cam, ok)) == [3, 5]
    static = place_static(boxes, clouds, cam, ok)
    assert sorted(static) == [0, 1, 3, 5, 7, 8]
    np.testing.assert_allclose(static[0].box.location, in_cam[2] + [0.0, 0.0, 2.0], atol=1e-9)  # from frame 2
    np.testing.assert_allclose(static[8].box.location, in_cam[6] - [0.0, 0.0, 2.0], atol=1e-9)  # from frame 6
    # a "static" object seen drifting 0.2 m / frame is placed only 2 frames out (0.4 <= 0.5 m), not 3 (0.6 m)
    near = place_static(boxes, clouds, cam, np.ones(T, bool), drift_per_frame=0.2, max_drift=0.5)
    assert sorted(near) == [0, 1, 3, 4, 5, 7, 8]
    assert sorted(place_static({2: boxes[2]}, {2: clouds[2]}, cam, np.ones(T, bool), 0.2, 0.5)) == [0, 1, 3, 4]


def test_labelable_and_occlusion_rules():
    K = np.array([[500.0, 0, 400], [0, 500.0, 150], [0, 0, 1]])
    assert labelable(_box(0.0, 15.0, 0.0), K, (800, 300), 0.5, 25.0)
    assert not labelable(_box(0.0, 60.0, 0.0), K, (800, 300), 0.5, 25.0)  # 12.5 px tall
    assert not labelable(_box(0.0, 1.0, 0.0), K, (800, 300), 0.5, 25.0)  # corners behind the camera
    assert not labelable(_box(-14.0, 15.0, 0.0), K, (800, 300), 0.5, 25.0)  # mostly left of the image
    cloud = np.array([[0.0, 1.0, 15.0], [0.5, 1.0, 15.0], [1.0, 1.0, 15.0], [1.5, 1.0, 15.0]])
    depth = np.full((300, 800), 15.0, np.float32)
    assert seen_share(cloud, depth, K) == 1.0
    depth[:, 410:] = 5.0  # a nearer object in front of the last three points (u = 417, 433, 450)
    assert seen_share(cloud, depth, K) == pytest.approx(0.25)
    depth[:, 410:] = 0.0  # no depth there: no evidence of occlusion
    assert seen_share(cloud, depth, K) == 1.0
    assert [occlusion_level(s) for s in (1.0, 0.8, 0.6, 0.3)] == [0, 0, 1, 2]
