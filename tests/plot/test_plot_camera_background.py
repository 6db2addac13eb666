"""Camera motion beside a queue of traffic with masks in a few frames only (the real clip's `gt` boxes),
against the fake world's exact poses; which background tracks are objects; the consistent window chain."""

import dataclasses

import numpy as np
import pytest

from plot_train.perception.protocols import Instances
from plot_train.plot.background import object_tracks
from plot_train.plot.camera_motion import ate
from plot_train.plot.config import CameraConfig, GroundingConfig
from plot_train.plot.grounding import ground_window
from plot_train.plot.pipeline import background_camera_motion, depths_for_tracks
from plot_train.plot.sequence import FinishedWindow, chain_windows, consistent_link
from tests.plot.plot_fakeworld import CAR, FakeObject, FakeWorld, ring_depth

MASKED_FRAMES = (3, 8)
ON = dict(track_visibility="pair", sparse_depth="triangles", depth_noise="auto", exclude_object_tracks=True,
          static_ground=True, ground_band=0.25)


@pytest.fixture(scope="module")
def queue():
    """Eight cars in three lanes driving at 0.9 m/frame beside and ahead of a camera at 1 m/frame, masks
    in two frames only, LiDAR-like ring depth: most background queries of the other frames land on cars."""
    lanes = ((-3.2, 7.0), (-3.2, 13.0), (0.0, 9.0), (0.0, 16.0), (3.2, 6.0), (3.2, 12.0), (-3.2, 19.0), (3.2, 19.0))
    w = FakeWorld([FakeObject("Car", CAR, xz, velocity=(0.0, 0.9), ry=-np.pi / 2) for xz in lanes], T=12)
    seg = w.perception().segmenter
    frames = w.window().frames
    inst = [seg.segment(f, ["Car"]) if t in MASKED_FRAMES else Instances.empty(w.height, w.width)
            for t, f in enumerate(frames)]
    g = ground_window(frames, inst, w.perception().tracker, GroundingConfig(), seed=0)
    sparse = np.stack([ring_depth(w.depth(t), w.K) for t in range(w.T)])
    return w, inst, g, sparse


def _motion(queue, **camera):
    w, inst, g, sparse = queue
    cam = dataclasses.replace(CameraConfig(), **camera)
    return background_camera_motion(g, depths_for_tracks(sparse, cam), w.K, cam, with_scale=False, seed=0,
                                    instances=inst, sparse=True)


def test_background_tracks_on_cars_are_found_through_the_masks_of_other_frames(queue):
    w, inst, g, _ = queue
    q = g.tracks.queries[g.background]
    t0, u, v = q[:, 0].astype(int), np.rint(q[:, 1]).astype(int), np.rint(q[:, 2]).astype(int)
    on_car = np.array([w.instance_map(t)[b, a] >= 0 for t, a, b in zip(t0, u, v)])
    assert on_car.mean() > 0.3  # the queries of the unmasked frames land on the queue
    hit = object_tracks(g, inst)
    print("car tracks found", hit[on_car].mean(), "static tracks flagged", hit[~on_car].mean())
    assert hit[on_car].mean() > 0.9
    assert hit[~on_car].mean() < 0.25


def test_the_switches_off_follow_the_queue_and_on_follow_the_world(queue):
    w = queue[0]
    off = ate(_motion(queue).cam_to_ref, w.poses)
    on = ate(_motion(queue, **ON).cam_to_ref, w.poses)
    print("ATE per frame off:", off.round(2), "on:", on.round(3))
    assert off.max() > 5.0  # 0.1 m/frame relative to the queue instead of 1 m/frame
    assert on.max() < 0.1
    # leaving out the tracks that enter an object's mask is what turns it; the rest sharpen it
    excl = ate(_motion(queue, exclude_object_tracks=True).cam_to_ref, w.poses)
    assert on.max() < excl.max() < 0.5 * off.max()


def test_the_ground_test_registers_on_road_tracks(queue):
    cm = _motion(queue, **ON)
    assert cm.ok.all() and not any("no ground test" in line for line in cm.log)
    no_ground = _motion(queue, **{**ON, "static_ground": False})
    assert ate(cm.cam_to_ref, queue[0].poses).max() <= ate(no_ground.cam_to_ref, queue[0].poses).max() + 0.02


def _step(z, yaw=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
    T[2, 3] = z
    return T


def test_consistent_link_keeps_the_estimate_that_agrees_with_the_other_two():
    before, after = _step(1.0, 0.01), _step(1.04, 0.012)
    assert consistent_link(_step(0.3), before, after) is after or consistent_link(_step(0.3), before, after) is before
    good = _step(1.02, 0.011)
    assert consistent_link(good, before, after) is good  # the middle one is the medoid
    mean = consistent_link(None, before, after)
    assert np.isclose(mean[2, 3], 1.02) and np.isclose(np.arctan2(mean[0, 2], mean[0, 0]), 0.011, atol=1e-6)
    assert consistent_link(_step(0.3), None, after)[2, 3] == 0.3  # nothing to vote with: the link stands


def test_chain_windows_with_a_wrong_link_recovers_the_straight_drive():
    def window(start):
        poses = np.stack([_step(float(t)) for t in range(5)])
        return FinishedWindow(poses, _step(0.2) if start else None, 0, [(start + t, []) for t in range(5)])

    first, second = window(0), window(5)
    pair, _ = chain_windows([first, second])
    cons, _ = chain_windows([first, second], "consistent")
    truth = np.arange(10.0)
    assert np.abs(pair[:, 2, 3] - truth).max() == pytest.approx(0.8)  # the bad link shifts the 2nd window
    assert np.allclose(cons[:, 2, 3], truth)
