"""The labeler's stage interfaces: each stage takes its own config section, the window link, the Enums."""

import inspect
import json

import numpy as np
import pytest

from plot_train.perception.protocols import DepthPrediction
from plot_train.plot import boxes, camera_motion, fusion, grounding, memory
from plot_train.plot.config import PlotConfig
from plot_train.plot.flags import BoxFlag, MotionState
from plot_train.plot.pipeline import label_window, window_link

# stage -> (the section parameter, its class name); ``from __future__ import annotations`` keeps
# annotations as strings
STAGES = [
    (grounding.ground_window, "grounding", "GroundingConfig"),
    (grounding.build_queries, "grounding", "GroundingConfig"),
    (camera_motion.estimate_camera_motion, "camera", "CameraConfig"),
    (memory.run_memory, "memory", "MemoryConfig"),
    (fusion.fuse_object, "fusion", "FusionConfig"),
    (fusion.fuse_object, "outliers", "OutlierConfig"),
    (fusion.remove_outliers, "outliers", "OutlierConfig"),
    (boxes.fit_track_boxes, "boxes", "BoxConfig"),
]


@pytest.mark.parametrize("stage,param,cls", STAGES, ids=lambda x: getattr(x, "__name__", str(x)))
def test_convention_stages_take_their_section_and_no_defaults(stage, param, cls):
    sig = inspect.signature(stage)
    assert sig.parameters[param].annotation == cls
    # no value of the config repeated as a default (one source of truth: the section dataclasses)
    defaults = {n: p.default for n, p in sig.parameters.items() if p.default is not inspect.Parameter.empty}
    assert set(defaults) <= {"cam_to_ref"}, defaults


def _rot_deg(R):
    return np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


def test_window_link_is_the_pairs_relative_pose(turning_scene):
    w = turning_scene
    frames = w.window().frames
    got = window_link(frames[5], frames[6], w.perception(), PlotConfig())
    want = np.linalg.inv(w.poses[5]) @ w.poses[6]  # cam 6 -> cam 5 (poses: cam_t -> cam_0)
    assert got is not None and got.shape == (4, 4)
    print("link translation error (m):", np.linalg.norm(got[:3, 3] - want[:3, 3]))
    assert np.linalg.norm(got[:3, 3] - want[:3, 3]) < 0.05
    assert _rot_deg(got[:3, :3].T @ want[:3, :3]) < 0.5
    # the camera moved 1 m: a link that returned the identity would fail the check above
    assert np.linalg.norm(want[:3, 3]) > 0.9


class _NoDepth:
    name = "no-depth"

    def estimate(self, frame, estimate_intrinsics=False):
        return DepthPrediction(np.zeros((frame.height, frame.width), np.float32))


def test_window_link_without_depth_is_none(scene):
    p = scene.perception()
    p.depth = _NoDepth()
    frames = scene.window().frames
    assert window_link(frames[0], frames[1], p, PlotConfig()) is None


def test_labels_carry_the_enums_and_write_the_same_strings(scene):
    lab = label_window(scene.window(), scene.perception())
    motions = [m for frame in lab.motion for m in frame]
    flags = [f for frame in lab.flags for box in frame for f in box]
    assert motions and all(isinstance(m, MotionState) for m in motions)
    assert set(json.loads(json.dumps(motions))) <= {"moving", "static"}
    assert {"moving", "static"} <= set(motions)
    values = {f.value for f in BoxFlag}
    assert all(f in values or BoxFlag.mask_source(f) is not None for f in flags)
    assert json.dumps(lab.flags) == json.dumps([[[str(f) for f in box] for box in frame] for frame in lab.flags])
