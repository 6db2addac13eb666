"""Camera motion (Eq. 4) against the fake world's exact poses."""

import numpy as np

from plot_train.plot.camera_motion import ate, estimate_camera_motion
from plot_train.plot.config import CameraConfig


def _motion(tr, depths, K, *, with_scale=False, **camera):
    """Eq. 4 with the default camera section, ``camera`` fields changed."""
    return estimate_camera_motion(tr.tracks, tr.visibility, depths, K, CameraConfig(**camera), with_scale=with_scale,
                                  seed=0, sparse=False)


def _grid_tracks(world, step=12, every=4):
    """Tracks of a pixel grid queried every ``every`` frames (objects included: nothing is masked)."""
    u, v = np.meshgrid(np.arange(4, world.width, step), np.arange(4, world.height, step))
    q = []
    for t in range(0, world.T, every):
        q.append(np.column_stack([np.full(u.size, t), u.ravel(), v.ravel()]))
    q = np.concatenate(q).astype(np.float32)
    tr = world.perception().tracker.track(world.window().frames, q)
    depths = np.stack([world.depth(t) for t in range(world.T)])
    return tr, depths


def _rot_err_deg(a, b):
    R = a[:3, :3].T @ b[:3, :3]
    return np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


def test_ate_under_5cm_with_clean_depth_turning_camera_and_unmasked_movers(turning_scene):
    w = turning_scene
    tr, depths = _grid_tracks(w)
    cm = _motion(tr, depths, w.K)
    err = ate(cm.cam_to_ref, w.poses)
    print("ATE per frame (m):", err.round(3), cm.method)
    assert cm.ok.all()
    assert err.max() < 0.05
    assert max(_rot_err_deg(a, b) for a, b in zip(cm.cam_to_ref, w.poses)) < 0.5


def test_chaining_when_few_tracks_reach_the_reference(scene):
    w = scene
    tr, depths = _grid_tracks(w)
    # force chaining: require more shared tracks than any frame has with frame 0
    cm = _motion(tr, depths, w.K, min_common=10**6)
    assert set(cm.method[1:]) == {"chained"}
    assert ate(cm.cam_to_ref, w.poses).max() < 0.1  # composed: a little drift is allowed


def test_sim3_recovers_a_depth_scale_drift(scene):
    w = scene
    tr, depths = _grid_tracks(w)
    scale = 1 + 0.02 * np.arange(w.T)  # the depth of frame t is 2 % per frame too far
    drifted = depths * scale[:, None, None]
    se3 = _motion(tr, drifted, w.K, ransac_threshold=0.5)
    sim3 = _motion(tr, drifted, w.K, with_scale=True, ransac_threshold=0.5)
    s = np.cbrt(np.linalg.det(sim3.cam_to_ref[:, :3, :3]))
    assert np.allclose(s, 1 / scale, atol=0.01)
    assert ate(sim3.cam_to_ref, w.poses).max() < ate(se3.cam_to_ref, w.poses).max()


def test_degenerate_inputs_give_identity_not_errors(scene):
    w = scene
    tr, depths = _grid_tracks(w)
    cm = _motion(tr, np.zeros_like(depths), w.K)
    assert np.allclose(cm.cam_to_ref, np.eye(4)) and not cm.ok[1:].any() and cm.log
    one = estimate_camera_motion(tr.tracks[:1], tr.visibility[:1], depths[:1], w.K, CameraConfig(), with_scale=False,
                                 seed=0, sparse=False)
    assert one.cam_to_ref.shape == (1, 4, 4) and one.ok.all()
    none = estimate_camera_motion(np.zeros((5, 0, 2)), np.zeros((5, 0), bool), depths[:5], w.K, CameraConfig(),
                                  with_scale=False, seed=0, sparse=False)
    assert np.allclose(none.cam_to_ref, np.eye(4))


def test_static_camera_is_identity(static_camera_scene):
    w = static_camera_scene
    tr, depths = _grid_tracks(w)
    cm = _motion(tr, depths, w.K)
    assert np.abs(cm.cam_to_ref[:, :3, 3]).max() < 0.02


def test_the_window_visibility_rule_drops_short_tracks_the_pair_rule_keeps(scene):
    """Tracks visible in half of the window: the appendix's 0.6-of-the-window rule has none left and
    drops itself (logged); the paper's V (the pair's mutual visibility) registers on them directly."""
    w = scene
    tr, depths = _grid_tracks(w)
    vis = tr.visibility.copy()
    T = vis.shape[0]
    start = tr.queries[:, 0].astype(int)
    for i, s in enumerate(start):  # each track visible from its query frame for T // 2 frames only
        vis[:, i] &= (np.arange(T) >= s) & (np.arange(T) < s + T // 2)
    short = type(tr)(tr.tracks, vis, tr.queries)
    window = _motion(short, depths, w.K, track_visibility="window")
    pair = _motion(short, depths, w.K, track_visibility="pair")
    assert any("visibility threshold dropped" in line for line in window.log)
    assert not any("visibility" in line for line in pair.log)
    assert pair.ok.all() and ate(pair.cam_to_ref, w.poses).max() < 0.1
