"""A Rerun recording (``.rrd``) of labeled windows: images, perception, labels and clouds over time.

Two feeds, one logger. Live, ``plot-train label --rerun FILE.rrd`` calls
``RunRecorder.log_window(job, window, perception, labels)`` per labeled window; offline,
``plot-train view RUN_DIR --out FILE.rrd`` (:mod:`plot_train.plot.command_view`) rebuilds the same
:class:`WindowRecord` from a finished run's files. Both go through :meth:`RunRecorder.log_record`.
Nothing here imports ``rerun`` until a recorder is opened (the ``viz`` extra; the package does
not need it).

Timeline: ``frame``, a running count of the frames logged (0, 1, 2, ... window after window, in
the order they were labeled), so that the viewer plays the run as one video. ``info`` says per
frame which window, sequence and frame (label file stem) it is.

Convention (3D):
    Each window is shown in its reference camera frame: the camera of its first frame, KITTI's
    (x right, y down, z forward, metres; rerun's view coordinates RDF), the frame ``cam_to_ref``
    maps into. A label of frame t (KITTI ``label_2``: bottom-centre ``location``, dims (h, w, l),
    yaw ``ry`` about +y, in camera t) becomes a rerun box with centre
    ``cam_to_ref[t] @ (location - (0, h/2, 0))``, half sizes ``(l/2, h/2, w/2)`` along the object's
    (x, y, z) axes and rotation ``R(cam_to_ref[t]) @ R_y(ry)`` (:func:`boxes_in_reference`).
    Ground truth is drawn the same way, in one colour, shifted from KITTI's rectified camera 0 into
    the image's camera by the P2 offset (zero on synthetic worlds).

Entity tree (paths are the constants below):
    world                        view coordinates RDF (static)
    world/camera                 pose of frame t in the reference frame (Transform3D)
    world/camera/image           pinhole (K, size) and the image
    world/camera/image/masks     the segmenter's instance masks (SegmentationImage, id = instance + 1)
    world/camera/image/detections  the segmenter's 2D boxes with class and score
    world/camera/image/labels    the labels' 2D boxes with class and track id
    world/camera/image/tracks/background, .../tracks/object   visible tracked points of frame t
    world/camera/image/depth     the depth map (metres)
    world/trajectory             camera centres of the window up to frame t
    world/labels                 the labels' 3D boxes (class, track id, motion, flags)
    world/truth                  ground-truth 3D boxes, where the data has them
    world/clouds                 the fused object clouds of the window
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from plot_train.data.kitti.objects import KittiObject
from plot_train.geometry.boxes import bottom_to_center
from plot_train.geometry.rotations import yaw_to_matrix
from plot_train.geometry.transforms import transform_points

APPLICATION_ID = "plot-train"
TIMELINE = "frame"
WORLD = "world"
CAMERA = "world/camera"
IMAGE = "world/camera/image"
MASKS = "world/camera/image/masks"
DETECTIONS = "world/camera/image/detections"
LABELS_2D = "world/camera/image/labels"
TRACKS_BACKGROUND = "world/camera/image/tracks/background"
TRACKS_OBJECT = "world/camera/image/tracks/object"
DEPTH = "world/camera/image/depth"
TRAJECTORY = "world/trajectory"
LABELS_3D = "world/labels"
TRUTH_3D = "world/truth"
CLOUDS = "world/clouds"
INFO = "info"

TRUTH_COLOUR = (40, 220, 60)  # ground truth: one green, apart from the per-track colours of the labels
BACKGROUND_COLOUR = (120, 150, 200)
OBJECT_POINT_COLOUR = (255, 140, 0)
# the 3D view opens behind and above the reference camera, looking down the road (metres, camera frame: y down)
EYE_POSITION = (0.0, -12.0, -14.0)
EYE_TARGET = (0.0, 0.0, 20.0)
FRUSTUM_DEPTH = 1.5  # m: the camera's drawn frustum (the image plane), small beside the scene
JPEG_QUALITY = 90  # images are stored JPEG-compressed: a KITTI frame is 1.4 MB raw, ~0.15 MB as JPEG


@dataclass
class WindowRecord:
    """What one window contributes to a recording, from either feed.

    Length rule: ``frame_names``, ``images``, ``objects``, ``track_ids``, ``motion``, ``flags`` and
    ``truth`` (when not None) have one entry per window frame (T), ``cam_to_ref`` is (T, 4, 4);
    per frame, ``objects[t]``, ``track_ids[t]``, ``motion[t]``, ``flags[t]`` have equal lengths.
    ``K`` (3, 3) pixels; ``images[t]`` (H, W, 3) uint8 RGB or None. Labels and truth are KITTI
    objects in camera t (truth already in the image's camera, see the module docstring).
    ``clouds``: track id -> (window index ``ref``, (n, 3) points in camera ``ref``).
    Perception, where known (live feed; tracks also from ``--segmenter none`` runs): ``tracks``
    (plot_train.perception.protocols.Tracks), ``background`` indices into its N axis,
    ``instances`` (per frame Instances) and ``depths`` (T, H, W) metres, 0 = invalid.
    """

    name: str
    sequence: str
    frame_names: list[str]
    K: np.ndarray
    cam_to_ref: np.ndarray
    images: list[np.ndarray | None]
    objects: list[list[KittiObject]]
    track_ids: list[list[int]]
    motion: list[list[str]]
    flags: list[list[list[str]]]
    truth: list[list[KittiObject]] | None = None
    clouds: dict[int, tuple[int, np.ndarray]] = field(default_factory=dict)
    tracks: object | None = None
    background: np.ndarray | None = None
    instances: list | None = None
    depths: np.ndarray | None = None
    keyframe: int | None = None
    log: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        T = len(self.frame_names)
        lists = {"images": self.images, "objects": self.objects, "track_ids": self.track_ids,
                 "motion": self.motion, "flags": self.flags}
        if self.truth is not None:
            lists["truth"] = self.truth
        for key, value in lists.items():
            if len(value) != T:
                raise ValueError(f"WindowRecord {self.name}: {key} has {len(value)} entries for {T} frames")
        if np.shape(self.cam_to_ref) != (T, 4, 4):
            raise ValueError(f"WindowRecord {self.name}: cam_to_ref is {np.shape(self.cam_to_ref)}, expected ({T}, 4, 4)")


@dataclass(frozen=True)
class RerunBoxes:
    """Boxes as rerun draws them, in the reference frame: ``centres`` / ``half_sizes`` (N, 3) metres,
    ``quaternions`` (N, 4) (x, y, z, w) of the box axes (object x = length, y = height, z = width)."""

    centres: np.ndarray
    half_sizes: np.ndarray
    quaternions: np.ndarray


def boxes_in_reference(objects: list[KittiObject], cam_to_ref: np.ndarray) -> RerunBoxes:
    """KITTI boxes of one frame (camera t) as rerun boxes in the reference frame.

    Convention: see the module docstring. ``cam_to_ref`` (4, 4) camera t -> reference camera; a
    similarity (scale folded into its 3x3, as plot_train.geometry.transforms) scales the sizes.
    """
    from scipy.spatial.transform import Rotation

    T = np.asarray(cam_to_ref, np.float64)
    if not objects:
        return RerunBoxes(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 4)))
    loc = np.array([o.location for o in objects], np.float64)
    dims = np.array([o.dims for o in objects], np.float64)  # (h, w, l)
    ry = np.array([o.ry for o in objects], np.float64)
    centres = transform_points(T, bottom_to_center(loc, dims))
    scale = float(np.cbrt(np.linalg.det(T[:3, :3])))
    rot = (T[:3, :3] / scale) @ yaw_to_matrix(ry)  # (N, 3, 3): object axes in the reference frame
    half = scale * np.stack([dims[:, 2], dims[:, 0], dims[:, 1]], 1) / 2.0
    return RerunBoxes(centres, half, Rotation.from_matrix(rot).as_quat())


def box_label(obj: KittiObject, track_id: int | None, motion: str | None, flags: list[str]) -> str:
    """The text shown on a box: class, track id, motion state and flags (e.g. ``Car #3 moving recovered``)."""
    parts = [obj.type] + ([f"#{track_id}"] if track_id is not None else []) + ([motion] if motion else [])
    return " ".join(parts + list(flags))


def track_colour(track_id: int) -> tuple[int, int, int]:
    """The colour of a track (0-255 RGB), the same one in every view (matplotlib's tab20)."""
    import matplotlib

    r, g, b = matplotlib.colormaps["tab20"](int(track_id) % 20)[:3]
    return int(255 * r), int(255 * g), int(255 * b)


def as_written(objects: list[KittiObject], offset: np.ndarray | None = None) -> list[KittiObject]:
    """The objects (in the image's camera) as their label file holds them: moved into label_2's frame
    by ``offset`` (metres, ``Frame.rect_to_cam_offset``; None = none), printed, read and moved back,
    so that a live recording shows the same boxes as one made later from the files."""
    from plot_train.data.kitti.labels import (
        format_label_line,
        from_label_frame,
        parse_label_line,
        to_label_frame,
    )

    off = np.zeros(3) if offset is None else offset
    printed = [parse_label_line(format_label_line(o, i)) for i, o in enumerate(to_label_frame(objects, off))]
    return from_label_frame(printed, off)


def record_from_labeling(name: str, window, perception, labels, truth: list[list[KittiObject]] | None = None
                         ) -> WindowRecord:
    """The live feed: a WindowRecord of a labeled Window, its WindowPerception (or None) and WindowLabels.

    Labels are logged as written (:func:`as_written`), on every frame of the window (a keyframe window
    writes only its keyframe's).
    """
    frames = window.frames
    g = perception.grounding if perception is not None else None
    return WindowRecord(
        name=name, sequence=window.sequence, frame_names=[f"{f.key[1]:06d}" for f in frames],
        K=np.asarray(frames[0].K, np.float64), cam_to_ref=np.asarray(labels.cam_to_ref, np.float64),
        images=[f.image for f in frames],
        objects=[as_written(o, f.rect_to_cam_offset) for o, f in zip(labels.objects, frames)],
        track_ids=labels.track_ids, motion=labels.motion, flags=labels.flags, truth=truth, clouds=dict(labels.clouds or {}),
        tracks=g.tracks if g is not None else None, background=g.background if g is not None else None,
        instances=perception.instances if perception is not None else None,
        depths=perception.depths if perception is not None else None, keyframe=window.keyframe,
        log=list(labels.log))


# ---------------------------------------------------------------------------------- ground truth
def truth_for_window(data: Path, window, keyframe_name: str | None = None) -> list[list[KittiObject]] | None:
    """Ground-truth boxes per window frame (camera t, in the image's camera), or None where the data has none.

    A synthetic world (``plot-train synth`` output) has them on every frame; a KITTI object folder
    (``DATA/training/label_2``) on the keyframe ``keyframe_name`` of a keyframe window.
    DontCare entries are left out.
    """
    from plot_train.data.kitti.labels import from_label_frame, read_label_file

    data = Path(data)
    T = len(window.frames)
    if (data / "sequences" / window.sequence / "gt.npz").is_file():
        from plot_train.data.synthetic.loader import load_truth

        labels = load_truth(data, window.sequence).labels
        return [[o for _, o in labels.get(f.key[1], []) if o.type != "DontCare"] for f in window.frames]
    path = data / "training" / "label_2" / f"{keyframe_name}.txt"
    if keyframe_name is None or window.keyframe is None or not path.is_file():
        return None
    frame = window.frames[window.keyframe]
    out: list[list[KittiObject]] = [[] for _ in range(T)]
    # rectified camera 0 -> the image's camera (P2 offset, metres)
    out[window.keyframe] = from_label_frame([o for o in read_label_file(path) if o.type != "DontCare"],
                                            frame.rect_to_cam_offset)
    return out


# ---------------------------------------------------------------------------------- recorder
class RunRecorder:
    """Writes one ``.rrd`` file: the frames of every window logged, on the ``frame`` timeline.

    The file is written under a temporary name beside ``path`` and renamed onto it by
    :meth:`close`, so a killed run never leaves a half-written recording under the final name.
    ``truth_data``: the dataset folder ground truth is read from (:func:`truth_for_window`), or None.
    """

    def __init__(self, path: str | os.PathLike, truth_data: str | os.PathLike | None = None):
        import rerun as rr

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._partial = self.path.with_name(f".{self.path.name}.partial")
        self.truth_data = Path(truth_data) if truth_data is not None else None
        self.frames_logged = 0
        self._rec = rr.RecordingStream(APPLICATION_ID)
        self._rec.set_log_time_enabled(False)  # the frame timeline alone: wall-clock times add nothing
        self._rec.save(self._partial, default_blueprint=blueprint())
        self._rec.log(WORLD, rr.ViewCoordinates.RDF, static=True)
        # mask id 0 is "no instance": transparent, so the image shows through
        self._rec.log(MASKS, rr.AnnotationContext([rr.AnnotationInfo(id=0, label="none", color=(0, 0, 0, 0))]),
                      static=True)

    # a hook of plot_train.plot.sequence.WindowWorker: it needs the masks, depth and tracks of the window
    needs_perception = True

    def __call__(self, task, labeled) -> None:
        """The worker hook (``hook(task, labeled)``): logs one labeled window (a LabeledWindow)."""
        self.log_window(task, labeled.window, labeled.labels.perception, labeled.labels)

    def log_window(self, job, window, perception, labels) -> None:
        """The ``plot-train label --rerun`` hook: one labeled window (a WindowTask, its Window, WindowPerception, WindowLabels)."""
        if not window.frames:
            return
        key = job.frame_names[0] if job.kind == "keyframe" else None
        truth = truth_for_window(self.truth_data, window, key) if self.truth_data is not None else None
        self.log_record(record_from_labeling(job.name, window, perception, labels, truth))

    def log_record(self, record: WindowRecord) -> None:
        """Log every frame of ``record`` at the next values of the ``frame`` timeline."""
        import rerun as rr

        first = self.frames_logged
        for t in range(len(record.frame_names)):
            self._rec.set_time(TIMELINE, sequence=first + t)
            if t == 0:
                self._rec.log(CLOUDS, _clouds(record))
            _log_camera(self._rec, record, t)
            _log_image_layers(self._rec, record, t)
            self._rec.log(LABELS_3D, _boxes3d(record.objects[t], record.cam_to_ref[t], record.track_ids[t],
                                              record.motion[t], record.flags[t]))
            truth = record.truth[t] if record.truth is not None else []
            self._rec.log(TRUTH_3D, _boxes3d(truth, record.cam_to_ref[t], None, None, None))
            self._rec.log(INFO, rr.TextDocument(_info_text(record, t), media_type=rr.MediaType.MARKDOWN))
        self.frames_logged = first + len(record.frame_names)

    def close(self) -> Path:
        """Flush the recording and move it onto its final name. Returns the path."""
        self._rec.flush()
        self._rec.disconnect()
        os.replace(self._partial, self.path)
        return self.path


def open_recorder(path: str | os.PathLike | None, truth_data: str | os.PathLike | None = None) -> RunRecorder | None:
    """A RunRecorder writing ``path``, or None when ``path`` is None (no ``--rerun``).

    Raises SystemExit naming the extra to install when rerun-sdk is missing.
    """
    if path is None:
        return None
    try:
        import rerun  # noqa: F401
    except ImportError:
        raise SystemExit("--rerun needs rerun-sdk: pip install 'plot-train[viz]' (or pip install rerun-sdk)") from None
    return RunRecorder(path, truth_data)


def blueprint():
    """The layout the recording opens with: image (with masks, boxes, tracks), depth and the window's log
    on the left, the 3D view on the right."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(name="image", origin=IMAGE, contents=["$origin/**", f"- {DEPTH}"]),
                rrb.Spatial2DView(name="depth", origin=IMAGE, contents=[DEPTH]),
                rrb.TextDocumentView(name="window", origin=INFO),
                row_shares=[3, 2, 1]),
            # the depth map's back-projected cloud would hide the boxes: it is in the depth view (and can be
            # added to the 3D view from the viewer's entity list)
            rrb.Spatial3DView(name="3D (reference camera of the window)", origin=WORLD, contents=["$origin/**", f"- {DEPTH}"],
                              eye_controls=rrb.EyeControls3D(position=EYE_POSITION, look_target=EYE_TARGET,
                                                             eye_up=(0.0, -1.0, 0.0))),
            column_shares=[1, 1]),
        collapse_panels=True)


# ---------------------------------------------------------------------------------- logging parts
def _boxes3d(objects, cam_to_ref, track_ids, motion, flags):
    import rerun as rr

    b = boxes_in_reference(objects, cam_to_ref)
    if track_ids is None:  # ground truth
        colours = [TRUTH_COLOUR] * len(objects)
        labels = [f"GT {o.type}" for o in objects]
        class_ids = None
    else:
        colours = [track_colour(i) for i in track_ids]
        labels = [box_label(o, i, m, f) for o, i, m, f in zip(objects, track_ids, motion, flags)]
        class_ids = [int(i) for i in track_ids]
    return rr.Boxes3D(centers=b.centres, half_sizes=b.half_sizes, quaternions=b.quaternions,
                      colors=np.array(colours, np.uint8).reshape(-1, 3), labels=labels, class_ids=class_ids)


def _log_camera(rec, record: WindowRecord, t: int) -> None:
    import rerun as rr

    T = record.cam_to_ref[t]
    rec.log(CAMERA, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
    image = record.images[t]
    if image is not None:
        h, w = image.shape[:2]
        rec.log(IMAGE, rr.Pinhole(image_from_camera=record.K, resolution=[w, h], camera_xyz=rr.ViewCoordinates.RDF,
                                  image_plane_distance=FRUSTUM_DEPTH))
        rec.log(IMAGE, rr.Image(image).compress(jpeg_quality=JPEG_QUALITY))
    rec.log(TRAJECTORY, rr.LineStrips3D([record.cam_to_ref[: t + 1, :3, 3]], colors=[(255, 255, 255)]))


def _log_image_layers(rec, record: WindowRecord, t: int) -> None:
    """Masks, detections, labels' 2D boxes, tracked points and depth of frame t."""
    import rerun as rr

    objs = record.objects[t]
    rec.log(LABELS_2D, rr.Boxes2D(array=np.array([o.bbox for o in objs]).reshape(-1, 4),
                                  array_format=rr.Box2DFormat.XYXY,
                                  labels=[f"{o.type} #{i}" for o, i in zip(objs, record.track_ids[t])],
                                  colors=np.array([track_colour(i) for i in record.track_ids[t]], np.uint8).reshape(-1, 3)))
    if record.instances is not None:
        inst = record.instances[t]
        ids = np.zeros(inst.masks.shape[1:], np.uint16)
        for k in range(len(inst)):
            ids[inst.masks[k]] = k + 1
        rec.log(MASKS, rr.SegmentationImage(ids, opacity=0.4))
        rec.log(DETECTIONS, rr.Boxes2D(array=_instance_boxes(inst), array_format=rr.Box2DFormat.XYXY,
                                       labels=[f"{c} {s:.2f}" for c, s in zip(inst.classes, inst.scores)]))
    if record.depths is not None:
        rec.log(DEPTH, rr.DepthImage(np.asarray(record.depths[t], np.float32), meter=1.0))
    if record.tracks is not None:
        visible = np.asarray(record.tracks.visibility[t], bool)
        is_bg = np.zeros(len(visible), bool)
        if record.background is not None:
            is_bg[np.asarray(record.background, np.int64)] = True
        xy = np.asarray(record.tracks.tracks[t], np.float32)
        rec.log(TRACKS_BACKGROUND, rr.Points2D(xy[visible & is_bg], colors=BACKGROUND_COLOUR, radii=1.5))
        rec.log(TRACKS_OBJECT, rr.Points2D(xy[visible & ~is_bg], colors=OBJECT_POINT_COLOUR, radii=1.5))


def _instance_boxes(inst) -> np.ndarray:
    if inst.boxes is not None:
        return np.asarray(inst.boxes, np.float64).reshape(-1, 4)
    from plot_train.plot.grounding import mask_boxes

    return mask_boxes(inst.masks).astype(np.float64).reshape(-1, 4)


def _clouds(record: WindowRecord):
    """All fused clouds of the window in its reference frame, coloured by track."""
    import rerun as rr

    points, colours = [np.zeros((0, 3))], [np.zeros((0, 3), np.uint8)]
    for tid, (ref, pts) in sorted(record.clouds.items()):
        if len(pts):
            points.append(transform_points(record.cam_to_ref[ref], np.asarray(pts, np.float64)))
            colours.append(np.tile(np.array(track_colour(tid), np.uint8), (len(pts), 1)))
    return rr.Points3D(np.concatenate(points), colors=np.concatenate(colours), radii=0.03)


def _info_text(record: WindowRecord, t: int) -> str:
    T = len(record.frame_names)
    key = " (keyframe)" if record.keyframe == t else ""
    head = (f"**window** {record.name}, sequence {record.sequence}, frame {record.frame_names[t]}{key}, "
            f"{t + 1} of {T}; {len(record.objects[t])} labels")
    return head + ("\n\n" + "\n".join(f"- {line}" for line in record.log) if record.log else "")
