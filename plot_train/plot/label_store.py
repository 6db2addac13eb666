"""Where labeled windows go and where training reads their frames back: one interface, two stores.

:class:`LabelStore` (what :class:`plot_train.plot.sequence.WindowWorker` writes through and a label
source reads from):

    done(task) -> bool                      the window is finished (a killed run never redoes it)
    write_window(task, labeled) -> int      write one LabeledWindow, finished marker last; returns the
                                            number of objects written
    read_frame(task, frame=None) -> list[KittiObject]
                                            one frame's labels (``frame``: a frame index, Frame.key[1];
                                            None: the task's keyframe); FileNotFoundError when the
                                            window is not there, naming what was looked for

:class:`KittiFolderStore`, what ``plot-train label`` writes (ROOT = --out):
    ROOT/<task.label_dir>/<frame name>.txt  KITTI label_2 lines; a sequence window writes every frame,
                                            a keyframe window its keyframe alone
    ROOT/<task.label_dir>/<frame name>.json the sidecar: track_ids, motion, flags, scores, window,
                                            frame_in_window, provenance
    ROOT/tracks/<window>.npz                with point tracks kept (--segmenter none): tracks T x N x 2
                                            (x, y) px, visibility T x N, queries N x 3 (t, x, y), frame_ids
    ROOT/windows/<window>.json              the finished marker (written last, atomically): frames,
                                            cam_to_ref, link_to_previous, n_tracks, log, stats, objects
    and per sequence (:func:`plot_train.plot.sequence.assemble_sequence`): poses and the KITTI
    tracking file, ROOT/sequences/SSSS/{poses.txt,label_02.txt} for a synthetic world's raw layout,
    else ROOT/poses/SSSS.txt and ROOT/label_02/SSSS.txt.

:class:`LabelCacheStore`, the label cache shared by training processes: one entry per window
(:class:`plot_train.plot.label_cache.LabelCache`), keyed by the window's identity, the labeler config
and the backends' identities; the entry's body holds the window's KITTI label lines per frame, track
ids, motion, flags, cam_to_ref, log and stats (:func:`labels_to_body`).

Frames: both stores write label lines in KITTI's ``label_2`` frame, rectified camera 0: PLOT's
objects (camera t's own frame, K alone) moved by each frame's metric P2 offset
(:func:`written_objects`; zero on synthetic worlds). ``cam_to_ref``, the poses and the sidecars
stay as they are: camera poses of the image's camera (camera 2's own frame), and no 3D fields. A
reader that puts labels back into PLOT's frame adds the offset again
(:func:`plot_train.data.kitti.labels.from_label_frame` with ``Frame.rect_to_cam_offset``); the
trainer reads them as written (it projects with the full P2).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

import numpy as np

from plot_train.data.kitti.labels import format_label_line, parse_label_line, read_label_file, to_label_frame
from plot_train.data.kitti.objects import KittiObject
from plot_train.plot.label_cache import LabelCache, cache_key
from plot_train.plot.sequence import FinishedWindow, LabeledWindow
from plot_train.plot.windows import WindowTask


class LabelStore(Protocol):
    """Write a labeled window, read a frame back (module docstring)."""

    def done(self, task: WindowTask) -> bool: ...

    def write_window(self, task: WindowTask, labeled: LabeledWindow) -> int: ...

    def read_frame(self, task: WindowTask, frame: int | None = None) -> list[KittiObject]: ...


def label_offsets(window) -> np.ndarray:
    """(T, 3) metres: each frame's ``Frame.rect_to_cam_offset`` (PLOT's frame = label_2's + offset)."""
    return np.array([f.rect_to_cam_offset for f in window.frames], np.float64).reshape(-1, 3)


def written_objects(labels, t: int, offsets: np.ndarray | None) -> list[KittiObject]:
    """Frame t's objects of a WindowLabels as a label file holds them: in rectified camera 0, i.e.
    PLOT's location minus ``offsets[t]`` (metres; None = no offset)."""
    return labels.objects[t] if offsets is None else to_label_frame(labels.objects[t], offsets[t])


def _written_frames(task: WindowTask, labeled: LabeledWindow) -> list[int]:
    """Window indices of the frames a task writes, in ``task.frame_names`` order."""
    if task.kind == "sequence":
        return list(range(len(labeled.labels.frame_ids)))
    return [labeled.keyframe_index]


# ---------------------------------------------------------------------------------- KITTI folder
class KittiFolderStore:
    """A ``plot-train label`` output folder (module docstring). ``provenance`` goes into every sidecar;
    ``synthetic_layout``: sequence files as a synthetic world's raw layout (``sequences/SSSS/``)."""

    def __init__(self, root: str | os.PathLike, *, provenance: dict | None = None,
                 synthetic_layout: bool = False) -> None:
        self.root = Path(root)
        self.provenance = provenance
        self.synthetic_layout = synthetic_layout

    def marker(self, task: WindowTask) -> Path:
        return self.root / "windows" / f"{task.name}.json"

    def label_path(self, label_dir: str, name: str) -> Path:
        return self.root / label_dir / f"{name}.txt"

    def done(self, task: WindowTask) -> bool:
        return self.marker(task).is_file()

    def write_window(self, task: WindowTask, labeled: LabeledWindow) -> int:
        from plot_train.data.atomic import atomic_save_npz, atomic_write_json
        from plot_train.data.kitti.labels import write_label_file
        from plot_train.data.kitti.sidecar import write_sidecar

        labels = labeled.labels
        offsets = label_offsets(labeled.window)
        written = 0
        for name, t in zip(task.frame_names, _written_frames(task, labeled)):
            path = self.label_path(task.label_dir, name)
            objs = written_objects(labels, t, offsets)
            write_label_file(path, objs)
            write_sidecar(path, {
                "track_ids": labels.track_ids[t], "motion": labels.motion[t], "flags": labels.flags[t],
                "scores": [o.score for o in objs], "window": task.name, "frame_in_window": int(t),
                "provenance": self.provenance,
            })
            written += len(objs)
        tracks = labels.point_tracks
        if tracks is not None:
            atomic_save_npz(self.root / "tracks" / f"{task.name}.npz", tracks=tracks.tracks,
                            visibility=tracks.visibility, queries=tracks.queries,
                            frame_ids=np.asarray(labels.frame_ids, np.int64))
        atomic_write_json(self.marker(task), {
            "window": task.name, "frames": list(task.frame_names), "cam_to_ref": labels.cam_to_ref,
            "link_to_previous": labeled.link_to_previous, "n_tracks": len(labels.tracks), "log": labels.log,
            # the window index whose camera each track's fused cloud (clouds/<window>_tNNN.ply) is in
            "cloud_refs": {str(tr.track_id): int(tr.ref) for tr in labels.tracks},
            "stats": labels.stats, "objects": written})
        return written

    def frame_name(self, task: WindowTask, frame: int | None = None) -> str:
        """The label-file stem of a frame of ``task`` (its keyframe's when ``frame`` is None)."""
        if task.kind == "keyframe":
            return task.frame_names[0]
        frame = task.keyframe if frame is None else frame
        name = f"{int(frame):06d}" if frame is not None else None
        if name not in task.frame_names:
            raise KeyError(f"window {task.name}: frame {frame} is not one of its frames")
        return name

    def read_frame(self, task: WindowTask, frame: int | None = None) -> list[KittiObject]:
        return self.read_first([(task.label_dir, self.frame_name(task, frame))], f"window {task.name}")

    def read_first(self, candidates: list[tuple[str, str]], what: str) -> list[KittiObject]:
        """The labels of the first existing ``(label_dir, name)`` of ``candidates`` (one frame seen in
        several output layouts). A missing file is an error, not an empty frame: ``plot-train label``
        writes a file for every frame, empty ones too."""
        paths = [self.label_path(d, n) for d, n in candidates]
        for path in paths:
            if path.is_file():
                return read_label_file(path)
        if not (self.root / "windows").is_dir():
            raise FileNotFoundError(f"{self.root}: not a `plot-train label` output folder (no windows/ markers)")
        raise FileNotFoundError(f"{self.root}: no labels for {what}; looked for "
                                f"{', '.join(str(p) for p in paths)} - is the labeling finished?")

    def read_finished(self, task: WindowTask) -> FinishedWindow | None:
        """A finished sequence window as the pose chain reads it (None when its marker is missing)."""
        from plot_train.data.kitti.sidecar import read_sidecar

        m = self.marker(task)
        if not m.is_file():
            return None
        info = json.loads(m.read_text())
        link = info.get("link_to_previous")
        frames = []
        for name in task.frame_names:
            path = self.label_path(task.label_dir, name)
            objs = read_label_file(path) if path.is_file() else []
            side = read_sidecar(path) or {}
            frames.append((int(name), [(tid, o) for o, tid in zip(objs, side.get("track_ids", []))]))
        return FinishedWindow(np.array(info["cam_to_ref"]), None if link is None else np.array(link),
                              int(info.get("n_tracks", 0)), frames)

    def write_sequence(self, sequence: str, poses: np.ndarray, by_frame: dict[int, list[tuple[int, KittiObject]]]
                       ) -> None:
        """poses.txt (cam_t -> cam_0 of the sequence) and the KITTI tracking label file of a sequence."""
        from plot_train.data.kitti.poses import write_poses
        from plot_train.data.kitti.tracking import write_tracking_labels

        if self.synthetic_layout:
            seq = self.root / "sequences" / sequence
            pose_path, track_path = seq / "poses.txt", seq / "label_02.txt"
        else:
            pose_path, track_path = self.root / "poses" / f"{sequence}.txt", self.root / "label_02" / f"{sequence}.txt"
        write_poses(pose_path, poses)
        write_tracking_labels(track_path, by_frame)


# ---------------------------------------------------------------------------------- label cache
def labels_to_body(labels, window_identity: dict, offsets: np.ndarray | None = None) -> dict:
    """A :class:`plot_train.plot.pipeline.WindowLabels` as a JSON-serialisable cache body.

    Objects are stored as KITTI label lines (the same text ``plot-train label`` writes, in label_2's
    frame: ``offsets`` (T, 3) metres as :func:`label_offsets` gives them, None = none), so an entry
    holds exactly what a label file would.
    """
    frames = []
    for t, fid in enumerate(labels.frame_ids):
        frames.append({
            "frame": int(fid),
            "lines": [format_label_line(o) for o in written_objects(labels, t, offsets)],
            "track_ids": [int(i) for i in labels.track_ids[t]],
            "motion": list(labels.motion[t]),
            "flags": [list(f) for f in labels.flags[t]],
        })
    return {
        "window": window_identity,
        "sequence": labels.sequence,
        "frames": frames,
        "cam_to_ref": labels.cam_to_ref.tolist(),
        "log": list(labels.log),
        "stats": {k: float(v) for k, v in labels.stats.items()},
    }


def body_frame_objects(body: dict, frame: int, where: str = "cache entry") -> list[KittiObject]:
    """The KITTI objects of sequence frame ``frame`` in a cache body; KeyError when the window lacks it."""
    for f in body["frames"]:
        if int(f["frame"]) == int(frame):
            return [parse_label_line(line, where, i + 1) for i, line in enumerate(f["lines"])]
    raise KeyError(f"{where}: frame {frame} is not in window {body.get('window')}")


class LabelCacheStore:
    """Labeled windows as label-cache entries (module docstring), keyed by :func:`cache_key` of the
    task's identity, ``plot_config`` (PlotConfig.to_dict()) and ``backends`` (Perception.identity())."""

    def __init__(self, cache: LabelCache | str | os.PathLike, plot_config: dict, backends: dict) -> None:
        self.cache = cache if isinstance(cache, LabelCache) else LabelCache(cache)
        self.plot_config = plot_config
        self.backends = backends

    def key(self, task: WindowTask) -> str:
        return cache_key(task.identity(), self.plot_config, self.backends)

    def path(self, task: WindowTask) -> Path:
        return self.cache.path(self.key(task))

    def done(self, task: WindowTask) -> bool:
        return self.cache.contains(self.key(task))

    def write_window(self, task: WindowTask, labeled: LabeledWindow) -> int:
        body = labels_to_body(labeled.labels, task.identity(), label_offsets(labeled.window))
        self.cache.store(self.key(task), body)
        return sum(len(o) for o in labeled.labels.objects)

    def read_frame(self, task: WindowTask, frame: int | None = None) -> list[KittiObject]:
        body = self.cache.load(self.key(task))
        if body is None:
            raise FileNotFoundError(f"{self.path(task)}: window {task.name} is not in the label cache")
        return body_frame_objects(body, task.keyframe if frame is None else frame, where=str(self.path(task)))

    def get_or_label(self, task: WindowTask, label: Callable[[], LabeledWindow]) -> tuple[dict, bool]:
        """The entry body of ``task``, labeled (``label()``) and stored under the key's lock when missing;
        and whether it was a hit (:meth:`LabelCache.get_or_compute`)."""
        def body() -> dict:
            labeled = label()
            return labels_to_body(labeled.labels, task.identity(), label_offsets(labeled.window))

        return self.cache.get_or_compute(self.key(task), body)
