"""Labeling a sequence window by window, and chaining the windows' poses into one sequence.

One path for ``plot-train label``, the training label source and the tools:

    label_task(task, perception, config)   a WindowTask -> LabeledWindow: its Window, the PLOT labels
                                           (:func:`plot_train.plot.pipeline.label_window`) and, for a
                                           later window of a sequence, its link to the previous one
    pipeline.window_link(prev_last, first, ...)  that link: one 2-frame camera registration, the previous
                                           window's last frame -> this window's first
    chain_windows(finished)                a sequence's finished windows -> poses (cam_t -> cam of the
                                           sequence's first frame) and tracking lines with track ids
                                           made unique across windows
    assemble_sequence(store, seq, tasks)   read the finished prefix of a sequence from a KITTI-folder
                                           store, chain it, write poses.txt and the tracking file
    WindowWorker / WorkerFactory           label one task, run its hooks (WindowPictures, ...) and
                                           write it through a label store: the worker of
                                           :mod:`plot_train.plot.engine`

Windows are labeled independently; only ``pipeline.window_link`` looks across a window boundary, and it loads
the frame it needs through the task (:meth:`WindowTask.load_previous_last_frame`), so windows can be
labeled in any order and in any process.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from plot_train.data.frames import Window
from plot_train.data.kitti.objects import KittiObject
from plot_train.plot.config import PlotConfig
from plot_train.plot.pipeline import WindowLabels, label_window, window_link
from plot_train.plot.windows import WindowTask


@dataclass
class LabeledWindow:
    """A labeled window task: the decoded window, its labels and ``link_to_previous``, the (4, 4)
    camera of this window's first frame -> camera of the previous window's last frame (metres;
    None for a first window, a keyframe window, or a registration that failed)."""

    window: Window
    labels: WindowLabels
    link_to_previous: np.ndarray | None = None

    @property
    def keyframe_index(self) -> int:
        """Index into the window of the keyframe (0 when the window marks none)."""
        return int(self.window.keyframe if self.window.keyframe is not None else 0)


def label_task(task: WindowTask, perception, config: PlotConfig, *, with_link: bool = True,
               return_clouds: bool = False, return_tracks: bool = False,
               return_perception: bool = False) -> LabeledWindow:
    """Load and label one window; ``with_link`` also registers a later sequence window to the one before.

    ``return_clouds`` / ``return_tracks`` / ``return_perception`` keep the fused clouds / the tracker's
    point tracks / the whole WindowPerception on the labels (:func:`plot_train.plot.pipeline.label_window`). Never raises on bad frames (label_window's
    rule); a window that cannot be loaded raises (the caller counts it as failed).
    """
    window = task.load()
    labels = label_window(window, perception, config, return_clouds=return_clouds, return_tracks=return_tracks,
                          return_perception=return_perception)
    link = None
    if with_link and task.links_to_previous() and window.frames:
        link = window_link(task.load_previous_last_frame(), window.frames[0], perception, config)
    return LabeledWindow(window, labels, link)


# ---------------------------------------------------------------------------------- sequences
@dataclass
class FinishedWindow:
    """What a sequence's pose and tracking files need of one finished window.

    ``cam_to_ref`` (T, 4, 4): camera of window frame t -> camera of the window's first frame;
    ``link_to_previous`` as :class:`LabeledWindow`'s; ``n_tracks``: track ids of the window are
    below it; ``frames``: per window frame, (frame number, [(track id in the window, object)]).
    """

    cam_to_ref: np.ndarray
    link_to_previous: np.ndarray | None
    n_tracks: int
    frames: list[tuple[int, list[tuple[int, KittiObject]]]]


def chain_windows(windows: list[FinishedWindow], link_rule: str = "pair") -> tuple[np.ndarray,
                                                                                 dict[int, list[tuple[int, KittiObject]]]]:
    """Poses (N, 4, 4), cam_t -> cam of the first window's first frame, of consecutive windows, and
    {frame number: [(track id, object)]} with each window's ids offset past the previous windows'.

    ``link_rule`` (``camera.link_rule``): "pair" chains each window with its link as registered, and a
    failed link (None) with the identity (its first camera is taken to be the previous window's last
    one); "consistent" chains with :func:`consistent_link` of the link and the frame steps on either
    side of the boundary.
    """
    poses: list[np.ndarray] = []
    lines = []
    T_prev_last = np.eye(4)  # first camera of the sequence <- last camera of the previous window
    id_offset = 0
    prev = None
    for w in windows:
        link = w.link_to_previous
        if link_rule == "consistent" and prev is not None:
            link = consistent_link(link, _last_step(prev.cam_to_ref), _first_step(w.cam_to_ref))
        link = link if link is not None else np.eye(4)
        base = T_prev_last @ link if poses else np.eye(4)
        for t, (frame, objects) in enumerate(w.frames):
            poses.append(base @ w.cam_to_ref[t])
            for tid, o in objects:
                lines.append((frame, tid + id_offset, o))
        T_prev_last = poses[-1]
        id_offset += w.n_tracks + 1
        prev = w
    by_frame: dict[int, list[tuple[int, KittiObject]]] = {}
    for f, tid, o in lines:
        by_frame.setdefault(f, []).append((tid, o))
    return np.array(poses), by_frame


def _last_step(cam_to_ref: np.ndarray) -> np.ndarray | None:
    """cam(last) -> cam(last - 1) of a window (None for a one-frame window)."""
    return np.linalg.inv(cam_to_ref[-2]) @ cam_to_ref[-1] if len(cam_to_ref) >= 2 else None


def _first_step(cam_to_ref: np.ndarray) -> np.ndarray | None:
    """cam(1) -> cam(0) of a window (None for a one-frame window)."""
    return np.linalg.inv(cam_to_ref[0]) @ cam_to_ref[1] if len(cam_to_ref) >= 2 else None


def consistent_link(link: np.ndarray | None, before: np.ndarray | None, after: np.ndarray | None) -> np.ndarray | None:
    """The window link (4, 4) that agrees with the camera's motion on both sides of the boundary.

    ``before`` / ``after``: the previous window's last frame step and this window's first (each
    cam(t+1) -> cam(t), like the link). Video frames are a fraction of a second apart, so the three
    are estimates of nearly the same step; the link is a 2-frame registration on its own tracks with
    none of the windows' object masks, the one most easily pulled by traffic. With all three, the
    medoid (the one with the least summed distance to the other two: translation metres + rotation
    radians) is kept, so one wrong estimate of the three cannot win; with the link missing (failed),
    the mean of the two steps (translation mean, rotation ``scipy`` mean); otherwise the link as it is.
    """
    if before is None or after is None:
        return link
    if link is None:
        from scipy.spatial.transform import Rotation

        out = np.eye(4)
        out[:3, :3] = Rotation.from_matrix(np.stack([before[:3, :3], after[:3, :3]])).mean().as_matrix()
        out[:3, 3] = 0.5 * (before[:3, 3] + after[:3, 3])
        return out
    cands = [before, link, after]
    cost = [sum(_se3_distance(a, b) for b in cands) for a in cands]
    return cands[int(np.argmin(cost))]


def _se3_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Translation difference (m) plus relative rotation angle (rad) of two 4x4 rigid transforms."""
    R = a[:3, :3].T @ b[:3, :3]
    angle = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])) + angle


def assemble_sequence(store, sequence: str, tasks: list[WindowTask], link_rule: str = "pair") -> int:
    """Write ``sequence``'s poses and tracking file from the finished prefix of its windows in ``store``
    (a :class:`plot_train.plot.label_store.KittiFolderStore`); returns the number of frames chained.

    Only a contiguous prefix of windows can be chained to the first camera: a window not finished
    yet (another shard's, a failed one) ends the chain. ``link_rule``: :func:`chain_windows`'.
    """
    finished = []
    for task in sorted((t for t in tasks if t.sequence == sequence and t.kind == "sequence"),
                       key=lambda t: t.seq_index):
        w = store.read_finished(task)
        if w is None:
            break
        finished.append(w)
    poses, by_frame = chain_windows(finished, link_rule)
    if len(poses):
        store.write_sequence(sequence, poses, by_frame)
    return len(poses)


# ---------------------------------------------------------------------------------- workers
def log_reasons(labels: WindowLabels) -> list[str]:
    """The reasons a window's log gives (one per line after the header; the text before ':')."""
    return [line.split(":")[0][:60] for line in labels.log[1:]]


class WindowPictures:
    """A worker hook: OUT/pictures/<window>_bev.png, <window>_frameTT.png (the keyframe, else the
    middle frame) and OUT/clouds/<window>_<track>.ply (the worker must return clouds)."""

    def __init__(self, out: str | Path) -> None:
        self.out = Path(out)

    def __call__(self, task: WindowTask, labeled: LabeledWindow) -> None:
        from plot_train.plot.viz import draw_boxes_on_frame, save_bev, save_clouds_ply

        labels, window = labeled.labels, labeled.window
        save_bev(self.out / "pictures" / f"{task.name}_bev.png", labels)
        t = labeled.keyframe_index if task.kind == "keyframe" else len(window.frames) // 2
        draw_boxes_on_frame(self.out / "pictures" / f"{task.name}_frame{t:02d}.png", window.frames[t],
                            labels.objects[t], labels.track_ids[t])
        save_clouds_ply(self.out / "clouds", task.name, labels)


Hook = Callable[[WindowTask, LabeledWindow], None]


class WindowWorker:
    """Labels one window task and writes it through ``store``; returns the engine's summary dict.

    ``hooks``: callables ``hook(task, labeled)`` run on each labeled window before the store writes
    it (pictures, recordings), so a finished window has had them all; ``return_clouds`` /
    ``keep_tracks``: keep the fused clouds (pictures need them) / the point tracks (the store writes
    them: ``--segmenter none``). A hook with a true ``needs_perception`` attribute (a recording) gets
    the window's perception outputs on ``labeled.labels.perception``.
    """

    def __init__(self, perception, config: PlotConfig, store, *, hooks: tuple[Hook, ...] = (),
                 return_clouds: bool = False, keep_tracks: bool = False) -> None:
        self.perception, self.config, self.store, self.hooks = perception, config, store, tuple(hooks)
        self.return_clouds, self.keep_tracks = return_clouds, keep_tracks
        self.keep_perception = any(getattr(h, "needs_perception", False) for h in self.hooks)

    def __call__(self, task: WindowTask) -> dict[str, Any]:
        t0 = time.perf_counter()
        labeled = label_task(task, self.perception, self.config, return_clouds=self.return_clouds,
                             return_tracks=self.keep_tracks, return_perception=self.keep_perception)
        for hook in self.hooks:
            hook(task, labeled)
        objects = self.store.write_window(task, labeled)
        return {"window": task.name, "frames": len(labeled.window.frames), "objects": int(objects),
                "reasons": log_reasons(labeled.labels), "seconds": time.perf_counter() - t0}


@dataclass
class WorkerFactory:
    """``make_worker`` of :mod:`plot_train.plot.engine`: builds a :class:`WindowWorker` where it is called.

    ``perception_kwargs``: keywords of :func:`plot_train.perception.registry.build_perception`
    (backend names, options, weights, device, world, sequences); ``perception``: backends already
    built in this process, reused instead (dropped when the factory is pickled, so each worker
    process builds its own); the rest as :class:`WindowWorker`'s (hooks must pickle too).
    """

    perception_kwargs: dict
    config: PlotConfig
    store: Any
    hooks: tuple[Hook, ...] = ()
    return_clouds: bool = False
    keep_tracks: bool = False
    perception: Any = None

    def __getstate__(self) -> dict:
        return {**self.__dict__, "perception": None}

    def __call__(self) -> WindowWorker:
        perception = self.perception
        if perception is None:
            from plot_train.perception.registry import build_perception

            perception = build_perception(**self.perception_kwargs)
        return WindowWorker(perception, self.config, self.store, hooks=self.hooks, return_clouds=self.return_clouds,
                            keep_tracks=self.keep_tracks)
