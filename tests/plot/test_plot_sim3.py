"""Sim(3) per registration (issue 15): the camera's and the objects' switches, and the objects taking
the camera's per-frame depth scale, against the fake world's exact depth scaled frame by frame."""

import numpy as np
import pytest

from plot_train.perception.protocols import DepthPrediction
from plot_train.plot.config import PlotConfig, preset
from plot_train.plot.pipeline import camera_scales, label_window


class JitterDepth:
    """The rendered depth of frame t times ``jitter[t]`` (a per-frame global scale, Tab. 6's temporal
    jitter), with seeded relative per-pixel noise ``noise``."""

    name = "jitter-depth"

    def __init__(self, world, jitter, noise=0.0):
        self.world, self.jitter, self.noise = world, np.asarray(jitter, float), noise

    def estimate(self, frame, estimate_intrinsics=False):
        t = frame.key[1]
        d = self.world.depth(t) * self.jitter[t]
        if self.noise:
            d = d * (1 + self.noise * np.random.default_rng(t).standard_normal(d.shape))
        return DepthPrediction(d.astype(np.float32))


def _jitter(T):
    return 1.0 + 0.04 * np.sin(1.7 * np.arange(T))  # +-4 %, frame 0 exact


def _perception(world, noise=0.0):
    p = world.perception()
    p.depth = JitterDepth(world, _jitter(world.T), noise)
    return p


@pytest.mark.parametrize("changes,camera_scaled", [
    ({}, False), ({"with_scale": True}, True), ({"camera_with_scale": True}, True),
    ({"object_with_scale": True}, False)])
def test_camera_scale_switch_reaches_the_camera_poses_only_where_set(scene, changes, camera_scaled):
    cfg = PlotConfig().replace(**changes)
    lab = label_window(scene.window(), _perception(scene), cfg)
    s = camera_scales(lab.cam_to_ref)
    jit = _jitter(scene.T)
    if camera_scaled:  # s_t x frame t's points are in frame 0's scale: s_t = jitter_0 / jitter_t
        np.testing.assert_allclose(s, jit[0] / jit, atol=0.01)
    else:
        np.testing.assert_allclose(s, 1.0, atol=1e-9)
    assert (cfg.camera_sim3, cfg.object_sim3) == (camera_scaled, bool(changes.get("with_scale")
                                                                      or changes.get("object_with_scale")))


def _records(world, perception, cfg):
    """The fused tracks (pipeline.fuse_tracks) of the window, through the pipeline's own stages."""
    from plot_train.plot import pipeline as P
    from plot_train.plot.memory import detection_centres, run_memory

    wp = P.run_perception(world.window(), perception, cfg)
    depths = P.depths_for_tracks(wp.depths, cfg.camera, wp.grounding.tracks)
    cm = P.background_camera_motion(wp.grounding, depths, world.K, cfg.camera, with_scale=cfg.camera_sim3, seed=0,
                                    instances=wp.instances)
    centres = detection_centres(wp.instances, wp.depths, world.K, cm.cam_to_ref)
    mem = run_memory(wp.instances, wp.grounding, centres, cfg.memory)
    return P.fuse_tracks(mem.tracks, wp, depths, world.K, cm.cam_to_ref, cfg, P.WindowLabels.empty("f", [], ""))


@pytest.mark.parametrize("noise,tol", [(0.0, 0.01), (0.03, 0.02)])
def test_objects_take_the_cameras_scale(scene, noise, tol):
    """With Sim(3) for both and ``object_scale="camera"`` every object registration t -> r carries the
    true ratio of the two frames' depth scales (jitter_r / jitter_t), from the camera (within 2 % with
    3 % per-pixel noise, the camera's own error); each frame's box cloud (the fused cloud in camera t)
    lies on its own lifted points, i.e. in its frame's depth scale."""
    jit = _jitter(scene.T)
    recs = _records(scene, _perception(scene, noise), preset("sim3"))
    assert len(recs) >= 4
    offsets = []
    for rec in recs:
        r = rec.fused.ref
        for t, M in rec.fused.to_ref.items():
            assert np.cbrt(np.linalg.det(M[:3, :3])) == pytest.approx(jit[r] / jit[t], abs=tol)
        # the fused cloud (whole object) in camera t against frame t's own (partial) points
        offsets += [np.linalg.norm(np.median(rec.clouds[t], 0) - np.median(p, 0)) / np.median(p[:, 2])
                    for t, p in rec.fused.frame_points.items() if t in rec.clouds and len(p)]
    assert np.median(offsets) < 0.03


def test_object_scale_is_validated():
    with pytest.raises(ValueError, match="object_scale"):
        PlotConfig().replace(object_scale="median")
