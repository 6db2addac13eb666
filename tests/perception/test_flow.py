"""The DIS flow tracker against exact ground truth: images warped by known motions, occluders."""

import os
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from plot_train.data.frames import Frame
from plot_train.perception.flow import FlowTracker, bilinear_sample
from plot_train.perception.protocols import PointTracker


def texture(h, w, seed=0):
    """A multi-scale random texture (uint8 grey), the kind of surface flow can follow."""
    rng = np.random.default_rng(seed)
    img = np.zeros((h, w), np.float32)
    for sigma, amp in ((1.5, 0.5), (4.0, 1.0), (12.0, 1.0)):
        img += amp * cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), sigma) * sigma
    img -= img.min()
    return (255 * img / img.max()).astype(np.uint8)


def frames_from(greys):
    K = np.array([[300.0, 0, 160], [0, 300, 120], [0, 0, 1]])
    return [Frame(image=np.repeat(g[..., None], 3, 2), K=K, key=("synthetic", t)) for t, g in enumerate(greys)]


def warp_sequence(base, H_step, T, size):
    """Frame t = base warped by H_step^t (frame t at x shows base at H^-t x): point p of frame 0
    is at H^t p in frame t."""
    out, H = [], np.eye(3)
    for _ in range(T):
        out.append(cv2.warpPerspective(base, H, size, flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT))
        H = H_step @ H
    return out


def apply_h(H, pts):
    p = np.c_[pts, np.ones(len(pts))] @ H.T
    return p[:, :2] / p[:, 2:]


def test_protocol_and_identity():
    tr = FlowTracker()
    assert isinstance(tr, PointTracker) and tr.name == "flow"  # the registry key
    assert tr.identity()["name"] == "flow-dis"  # the name label-cache keys and sidecars hold (before the registry)
    assert tr.identity()["preset"] == "medium" and tr.identity()["fb_beta"] == 0.5


def test_subpixel_translation_forward_and_backward_from_any_frame():
    W, H, T = 320, 240, 8
    d = np.array([1.7, -0.6])
    base = texture(H, W, 1)
    greys = warp_sequence(base, np.array([[1, 0, d[0]], [0, 1, d[1]], [0, 0, 1]]), T, (W, H))
    rng = np.random.default_rng(0)
    q_t = rng.integers(0, T, 60)
    q_xy = rng.uniform([40, 40], [W - 40, H - 40], (60, 2))
    queries = np.c_[q_t, q_xy].astype(np.float32)
    out = FlowTracker().track(frames_from(greys), queries)
    assert out.tracks.shape == (T, 60, 2) and out.visibility.shape == (T, 60)
    truth = q_xy[None] + (np.arange(T)[:, None, None] - q_t[None, :, None]) * d  # exact
    err = np.linalg.norm(out.tracks - truth, axis=2)
    assert np.median(err) < 0.15 and err.max() < 1.0
    assert np.allclose(out.tracks[q_t, np.arange(60)], q_xy, atol=1e-4)
    assert out.visibility.mean() > 0.95


def test_zoom_like_driving_forward_end_point_error():
    # 2 % zoom per frame about the principal point (a camera driving towards a wall), 10 frames.
    W, H, T = 320, 240, 10
    c = np.array([160.0, 120.0])
    S = np.array([[1.02, 0, 0], [0, 1.02, 0], [0, 0, 1]])
    C = np.array([[1, 0, c[0]], [0, 1, c[1]], [0, 0, 1]])
    Hs = C @ S @ np.linalg.inv(C)
    greys = warp_sequence(texture(H, W, 2), Hs, T, (W, H))
    q = np.random.default_rng(1).uniform([110, 80], [210, 160], (50, 2))
    out = FlowTracker().track(frames_from(greys), np.c_[np.zeros(50), q].astype(np.float32))
    truth = apply_h(np.linalg.matrix_power(Hs, T - 1), q)
    err = np.linalg.norm(out.tracks[-1] - truth, axis=1)
    assert np.median(err) < 0.5, np.median(err)
    assert out.visibility[-1].mean() > 0.9


def test_occluded_points_become_invisible_and_stay_lost():
    # Static background; an occluder (own texture) slides right 6 px per frame over it.
    W, H, T = 320, 240, 12
    bg = texture(H, W, 3)
    occ = texture(80, 60, 4)
    greys, x0 = [], 40
    for t in range(T):
        g = bg.copy()
        g[80:160, x0 + 6 * t:x0 + 6 * t + 60] = occ
        greys.append(g)
    # Background query points in the occluder's path (covered from some frame on) and away from it.
    path = np.array([[x, y] for x in range(110, 160, 10) for y in (100, 120, 140)], float)
    free = np.array([[x, y] for x in range(40, 300, 40) for y in (30, 210)], float)
    q = np.r_[path, free]
    out = FlowTracker().track(frames_from(greys), np.c_[np.zeros(len(q)), q].astype(np.float32))
    covered = np.zeros((T, len(q)), bool)
    for t in range(T):
        covered[t] = (q[:, 0] >= x0 + 6 * t - 0.5) & (q[:, 0] < x0 + 6 * t + 60) & (q[:, 1] >= 80) & (q[:, 1] < 160)
    # Ground truth visibility: not covered now and never covered since frame 0 (no re-acquisition).
    truly_visible = ~np.maximum.accumulate(covered, axis=0)
    pred = out.visibility
    precision = (pred & truly_visible).sum() / pred.sum()
    lost_recall = (~pred & ~truly_visible).sum() / (~truly_visible).sum()
    assert precision > 0.97 and lost_recall > 0.9, (precision, lost_recall)
    assert out.visibility[:, len(path):].all()  # free points stay visible
    lost = ~out.visibility
    assert (np.maximum.accumulate(lost, axis=0) == lost).all()  # once lost, lost


def test_points_leaving_the_image_are_invisible():
    W, H, T = 200, 120, 6
    greys = warp_sequence(texture(H, W, 5), np.array([[1, 0, 8.0], [0, 1, 0], [0, 0, 1]]), T, (W, H))
    q = np.array([[0, 180, 60], [0, 60, 60]], np.float32)
    out = FlowTracker().track(frames_from(greys), q)
    assert out.visibility[:, 1].all()
    assert not out.visibility[3:, 0].any()  # x = 180 + 8 t leaves the 200-px image at t = 3


def test_flows_are_computed_once_per_window():
    W, H, T = 160, 120, 5
    greys = warp_sequence(texture(H, W, 6), np.array([[1, 0, 1.0], [0, 1, 1.0], [0, 0, 1]]), T, (W, H))
    frames = frames_from(greys)
    tr = FlowTracker()
    a = tr.track(frames, np.array([[0, 50, 50]], np.float32))
    assert tr.last_flow_seconds > 0
    b = tr.track(frames, np.array([[0, 50, 50], [4, 80, 60]], np.float32))
    assert tr.last_flow_seconds == 0.0  # cached
    assert np.array_equal(a.tracks[:, 0], b.tracks[:, 0])
    empty = tr.track(frames, np.zeros((0, 3), np.float32))
    assert empty.tracks.shape == (T, 0, 2)
    with pytest.raises(ValueError, match="integer positions"):
        tr.track(frames, np.array([[5, 1, 1]], np.float32))


def _slow_bilinear(field, x, y):
    h, w = field.shape[:2]
    x, y = min(max(x, 0), w - 1), min(max(y, 0), h - 1)
    x0, y0 = int(np.floor(x)), int(np.floor(y))
    x1, y1 = min(x0 + 1, w - 1), min(y0 + 1, h - 1)
    ax, ay = x - x0, y - y0
    return ((1 - ax) * (1 - ay) * field[y0, x0] + ax * (1 - ay) * field[y0, x1]
            + (1 - ax) * ay * field[y1, x0] + ax * ay * field[y1, x1])


@settings(max_examples=50, deadline=None)
@given(st.floats(-2, 12), st.floats(-2, 9), st.integers(0, 100))
def test_bilinear_sample_matches_slow_reference(x, y, seed):
    field = np.random.default_rng(seed).normal(size=(8, 11, 2)).astype(np.float32)
    got = bilinear_sample(field, np.array([[x, y]]))[0]
    assert np.allclose(got, _slow_bilinear(field, x, y), atol=1e-5)


def _shared_data():
    env = os.environ.get("PLOT_TRAIN_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"


@pytest.mark.realdata
def test_real_clip_forward_backward_consistency():
    clip = _shared_data() / "kitti_raw_clip"
    if not clip.is_dir():
        pytest.skip(f"shared KITTI raw clip not found at {clip} (set PLOT_TRAIN_SHARED_DATA)")
    from plot_train.data.loaders.kitti_raw import load_kitti_raw

    seq = load_kitti_raw(clip)[0]
    frames = seq.frames(range(8))
    xs, ys = np.meshgrid(np.arange(20, 1222, 40), np.arange(20, 355, 40))
    q = np.c_[np.full(xs.size, 4), xs.ravel(), ys.ravel()].astype(np.float32)
    out = FlowTracker().track(frames, q)
    # Real frames, slow traffic: most of a query grid passes the forward-backward test 3-4 frames
    # either way; tracks stay finite everywhere.
    assert out.visibility[0].mean() > 0.5 and out.visibility[-1].mean() > 0.5
    assert np.isfinite(out.tracks).all()
