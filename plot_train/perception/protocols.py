"""The three perception protocols PLOT reads, and the plain data they return.

Every backend (simulated, OpenCV flow, real foundation models) implements one of these. None of
them hands PLOT object ids or camera poses: those are what PLOT estimates.

Conventions:
    masks are (N, H, W) bool; pixel (row v, column u).
    depth is (H, W) float32 metres along the camera z axis; invalid pixels are 0 (never NaN).
    track coordinates are (x=u, y=v) pixels, float32; visibility is bool.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from plot_train.data.frames import Frame


@dataclass
class Instances:
    """2D instances of one frame. Length rule: len(classes) == len(scores) == masks.shape[0]."""

    masks: np.ndarray  # (N, H, W) bool
    classes: list[str]
    scores: np.ndarray  # (N,) float in [0, 1]
    boxes: np.ndarray | None = None  # (N, 4) left, top, right, bottom pixels; derived from masks if None
    source: list[str] | None = None  # per instance, how the mask was made (e.g. "depth_mode", "eroded_box")

    def __len__(self) -> int:
        return int(self.masks.shape[0])

    @staticmethod
    def empty(height: int, width: int) -> Instances:
        return Instances(np.zeros((0, height, width), bool), [], np.zeros(0, np.float32))


@dataclass
class DepthPrediction:
    """Metric depth of one frame (metres, 0 = invalid) and, when asked for, estimated intrinsics."""

    depth: np.ndarray  # (H, W) float32
    K: np.ndarray | None = None  # (3, 3) estimated intrinsics, or None when the given K was used


@dataclass
class Tracks:
    """Point tracks over a window. Length rule: tracks.shape[:2] == visibility.shape == (T, N).

    ``queries`` (N, 3) are the (t, x, y) query points the tracks start from; at t = queries[i, 0]
    the track equals the query and is visible.
    """

    tracks: np.ndarray  # (T, N, 2) float32 pixels (x, y)
    visibility: np.ndarray  # (T, N) bool
    queries: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))


@runtime_checkable
class Segmenter(Protocol):
    """Frame + class prompts -> instance masks with classes and scores (no ids)."""

    name: str

    def segment(self, frame: Frame, prompts: Sequence[str]) -> Instances: ...


@runtime_checkable
class DepthEstimator(Protocol):
    """Frame -> metric depth (metres) and, with ``estimate_intrinsics``, an estimated K."""

    name: str

    def estimate(self, frame: Frame, estimate_intrinsics: bool = False) -> DepthPrediction: ...


@runtime_checkable
class PointTracker(Protocol):
    """Window of frames + query points (t, x, y) -> tracks (T x N x 2) and visibility (T x N)."""

    name: str

    def track(self, frames: Sequence[Frame], queries: np.ndarray) -> Tracks: ...


@dataclass
class Perception:
    """The three backends PLOT runs on a window; ``identity()`` enters the label cache key."""

    segmenter: Segmenter | None
    depth: DepthEstimator
    tracker: PointTracker

    def identity(self) -> dict:
        def ident(backend) -> object:
            if backend is None:
                return None
            fn = getattr(backend, "identity", None)
            return fn() if callable(fn) else backend.name

        return {"segmenter": ident(self.segmenter), "depth": ident(self.depth), "tracker": ident(self.tracker)}
