"""KITTI-360 3D bounding boxes (``data_3d_bboxes/train/SEQ.xml``) converted to KITTI label conventions.

Format facts relied on (KITTI-360 documentation and kitti360Scripts ``helpers/annotation.py``):
every annotated object is a child of the XML root with ``transform`` (an OpenCV matrix: ``rows``,
``cols``, ``data``; 4 x 4 local -> world, its 3 x 3 block holding rotation times scale),
``vertices`` (8 x 3, the local unit box), ``semanticId`` (KITTI-360's "kittiId"), ``instanceId``,
``start_frame`` / ``end_frame`` and ``timestamp`` (-1 for a static object, valid over
[start_frame, end_frame]; else the one frame of a dynamic object's pose), and usually a ``label``
text. World z points up; the local box's x axis is the object's length, z its height.

Conversion into the rectified camera 00 of frame t (``cam0_to_world.txt``), KITTI conventions
(bottom-centre location, dims (h, w, l), yaw ry about +y, alpha = ry - atan2(x, z)):
    * the vertices go to the camera (X_cam = inv(cam0_to_world[t]) X_world);
    * the box axes are the transform's columns moved into the camera; their norms are the extents;
      h is the extent of the axis closest to camera y, l the longer of the other two, w the other;
    * ry = atan2(-d_z, d_x) of the length axis d (KITTI: R_y(ry) maps (1, 0, 0) to
      (cos ry, 0, -sin ry)); location = vertex centroid + (0, h / 2, 0);
    * the 2D box is the image bounding box of the projected vertices in front of the camera,
      clipped; truncation = 1 - clipped area / unclipped area; occlusion is unknown: 0.
Classes: car -> Car, truck -> Truck, person -> Pedestrian, rider and bicycle -> Cyclist,
caravan / trailer -> Van; others are skipped (``KITTI360_TO_KITTI``).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plot_train.data.kitti.objects import KittiObject
from plot_train.data.loaders._io import FileFormatError, require_file

KITTI360_TO_KITTI = {"car": "Car", "truck": "Truck", "person": "Pedestrian", "rider": "Cyclist",
                     "bicycle": "Cyclist", "caravan": "Van", "trailer": "Van"}
# kittiId -> name for files without <label> (kitti360Scripts helpers/labels.py, the kittiId column).
KITTI360_ID_NAMES = {11: "person", 12: "rider", 13: "car", 14: "truck", 15: "bus", 16: "train",
                     17: "motorcycle", 18: "bicycle"}


@dataclass
class Kitti360Box:
    """One annotated box: ``name`` (KITTI-360 class), ids, frame range, local -> world (4, 4) and
    the 8 world vertices (8, 3)."""

    name: str
    semantic_id: int
    instance_id: int
    start_frame: int
    end_frame: int
    timestamp: int
    transform: np.ndarray
    vertices_world: np.ndarray

    def valid_at(self, frame: int) -> bool:
        if self.timestamp >= 0:
            return frame == self.timestamp
        return self.start_frame <= frame <= self.end_frame


def _opencv_matrix(node, path: Path, field: str) -> np.ndarray:
    if node is None:
        raise FileFormatError(path, field, "missing")
    try:
        rows, cols = int(node.find("rows").text), int(node.find("cols").text)
        data = np.array([float(v) for v in node.find("data").text.split()])
    except (AttributeError, ValueError) as exc:
        raise FileFormatError(path, field, f"not an OpenCV matrix ({exc})") from None
    if data.size != rows * cols:
        raise FileFormatError(path, field, f"{rows} x {cols} matrix with {data.size} values")
    return data.reshape(rows, cols)


def _xml_int(child, path: Path, field: str, name: str, default: int) -> int:
    node = child.find(name)
    if node is None or node.text is None:
        return default
    try:
        return int(node.text.strip())
    except ValueError:
        raise FileFormatError(path, field, f"not an integer: {node.text!r}") from None


def read_kitti360_boxes(path: str | os.PathLike) -> list[Kitti360Box]:
    """Every box of a KITTI-360 bounding-box XML file (children without ``transform`` are skipped)."""
    path = require_file(path, "KITTI-360 3D boxes XML")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise FileFormatError(path, None, f"not XML ({exc})") from None
    out = []
    for child in root:
        if child.find("transform") is None:
            continue
        tag = child.tag

        def integer(name: str, default: int, child=child, tag=tag) -> int:
            return _xml_int(child, path, f"{tag}/{name}", name, default)

        sem = integer("semanticId", -1)
        label = child.find("label")
        name = label.text.strip() if label is not None and label.text else KITTI360_ID_NAMES.get(sem, "unknown")
        T = _opencv_matrix(child.find("transform"), path, f"{tag}/transform")
        V = _opencv_matrix(child.find("vertices"), path, f"{tag}/vertices")
        if T.shape != (4, 4) or V.shape != (8, 3):
            raise FileFormatError(path, tag, f"transform {T.shape} / vertices {V.shape}, expected (4, 4) / (8, 3)")
        out.append(Kitti360Box(name=name, semantic_id=sem, instance_id=integer("instanceId", -1),
                               start_frame=integer("start_frame", -1), end_frame=integer("end_frame", -1),
                               timestamp=integer("timestamp", -1), transform=T,
                               vertices_world=V @ T[:3, :3].T + T[:3, 3]))
    return out


def box_to_kitti(box: Kitti360Box, world_to_cam: np.ndarray, K: np.ndarray, width: int, height: int,
                 min_depth: float = 0.5) -> KittiObject | None:
    """The KITTI label of ``box`` in the camera (rules in the module docstring); None when the box
    is not of a KITTI class, lies behind the camera, or projects outside the image."""
    cls = KITTI360_TO_KITTI.get(box.name)
    if cls is None:
        return None
    Vc = box.vertices_world @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
    front = Vc[:, 2] > min_depth
    if not front.any():
        return None
    axes = world_to_cam[:3, :3] @ box.transform[:3, :3]  # columns: local axes in the camera, scaled
    ext = np.linalg.norm(axes, axis=0)
    dirs = axes / np.maximum(ext, 1e-12)
    up = int(np.argmax(np.abs(dirs[1])))
    others = [i for i in range(3) if i != up]
    li, wi = (others[0], others[1]) if ext[others[0]] >= ext[others[1]] else (others[1], others[0])
    h, w, length = ext[up], ext[wi], ext[li]
    d = dirs[:, li]
    ry = float(np.arctan2(-d[2], d[0]))
    location = Vc.mean(axis=0) + np.array([0.0, h / 2.0, 0.0])
    uv = Vc[front] @ np.asarray(K).T
    uv = uv[:, :2] / uv[:, 2:3]
    raw = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
    clipped = np.clip(raw, [0, 0, 0, 0], [width - 1, height - 1, width - 1, height - 1])
    area = max(raw[2] - raw[0], 0) * max(raw[3] - raw[1], 0)
    carea = max(clipped[2] - clipped[0], 0) * max(clipped[3] - clipped[1], 0)
    if carea <= 0:
        return None
    truncated = float(np.clip(1.0 - carea / area, 0.0, 1.0)) if area > 0 else 1.0
    if not front.all():
        truncated = max(truncated, 1.0 - front.mean())
    alpha = float(np.arctan2(np.sin(ry - np.arctan2(location[0], location[2])),
                             np.cos(ry - np.arctan2(location[0], location[2]))))
    return KittiObject(type=cls, truncated=truncated, occluded=0, alpha=alpha, bbox=clipped,
                       dims=np.array([h, w, length]), location=location, ry=float(np.arctan2(np.sin(ry), np.cos(ry))))


def kitti360_labels(boxes: list[Kitti360Box], cam0_to_world: dict[int, np.ndarray], frames: list[int],
                    K: np.ndarray, width: int, height: int) -> dict[int, list[tuple[int, KittiObject]]]:
    """{frame: [(instance id, KittiObject)]} for the frames that have a pose (KITTI tracking-like)."""
    out: dict[int, list[tuple[int, KittiObject]]] = {}
    for t in frames:
        if t not in cam0_to_world:
            continue
        w2c = np.linalg.inv(cam0_to_world[t])
        objs = []
        for b in boxes:
            if b.valid_at(t):
                o = box_to_kitti(b, w2c, K, width, height)
                if o is not None:
                    objs.append((b.semantic_id * 1000 + b.instance_id, o))
        out[t] = objs
    return out


def sequence_labels(sequence) -> dict[int, list[tuple[int, KittiObject]]]:
    """KITTI labels of a :func:`load_kitti360_sequence` FrameSequence from its boxes XML.

    Needs ``meta['boxes_path']`` and ``meta['cam0_to_world']``; the image size is read from the
    first frame. Frames without a pose get no entry.
    """
    from plot_train.data.loaders._io import read_image_rgb

    if "boxes_path" not in sequence.meta or "cam0_to_world" not in sequence.meta:
        raise FileNotFoundError(f"KITTI-360 sequence {sequence.name!r}: no data_3d_bboxes XML or no "
                                "data_poses/cam0_to_world.txt found")
    h, w = read_image_rgb(sequence.records[0].image_path).shape[:2]
    return kitti360_labels(read_kitti360_boxes(sequence.meta["boxes_path"]), sequence.meta["cam0_to_world"],
                           sequence.frame_ids, sequence.records[0].K, w, h)
