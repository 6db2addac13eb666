"""Where 3D boxes lose AP: KITTI AP again with one attribute of each matched box taken from the ground truth.

The oracle analysis of MonoDLE (Ma et al., "Delving into Localization Errors for Monocular 3D
Object Detection", CVPR 2021, Tab. 1): a box whose 2D box overlaps a ground truth of its class at
2D IoU >= ``match_iou`` gets that ground truth's depth, or 3D size, or heading, or everything but
its depth, and the whole set is scored again with the unchanged KITTI AP. The AP that rises most
names the attribute that limits it. Boxes that match nothing are scored as they are, so false
positives still count; the score and the 2D box are never changed, so the ranking is unchanged.

Substitutions (:data:`SUBSTITUTIONS`), frames as in :mod:`plot_train.data.kitti.objects`
(rectified camera 0, metres, bottom-centre ``location``, y down):

* ``none``: the boxes as given (the ordinary AP).
* ``depth``: the 3D centre (``location`` minus half the height) slides along its ray from camera 2's
  centre until its z equals the ground truth's centre z, so its image projection stays put: only
  the distance changes, as a better depth estimate would change it.
* ``location``: the ground truth's bottom centre (depth and the projected centre).
* ``dims``: the ground truth's (h, w, l), the 3D centre kept.
* ``heading``: the ground truth's ry (alpha recomputed from it).
* ``all_but_depth``: the ground truth box slid along *its* ray to the box's own centre z: what
  the depth error alone costs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from plot_train.data.kitti.objects import KittiObject
from plot_train.geometry.boxes import bottom_to_center, ry_to_alpha
from plot_train.geometry.iou import iou_2d

SUBSTITUTIONS = ("none", "depth", "location", "dims", "heading", "all_but_depth")


def _centre(o: KittiObject) -> np.ndarray:
    """3D box centre (rectified camera 0, metres): the bottom centre raised by half the height."""
    return bottom_to_center(o.location, o.dims)


def _with_centre(o: KittiObject, centre: np.ndarray, dims: np.ndarray, ry: float) -> KittiObject:
    """``o`` with this 3D centre, size and yaw; location and alpha follow from them."""
    loc = np.asarray(centre, np.float64) + np.array([0.0, dims[0] / 2.0, 0.0])
    return dataclasses.replace(o, location=loc, dims=np.asarray(dims, np.float64).copy(), ry=float(ry),
                               alpha=float(ry_to_alpha(ry, loc[0], loc[2])))


def slide_along_ray(point: np.ndarray, z: float, camera_centre: np.ndarray) -> np.ndarray:
    """The point on the ray from ``camera_centre`` through ``point`` whose z is ``z`` (all in the
    same frame, metres; the ray must not be parallel to the image plane)."""
    point, camera_centre = np.asarray(point, np.float64), np.asarray(camera_centre, np.float64)
    d = point - camera_centre
    if abs(d[2]) < 1e-9:
        raise ValueError(f"the ray from {camera_centre} through {point} is parallel to the image plane")
    return camera_centre + d * ((z - camera_centre[2]) / d[2])


def substitute(box: KittiObject, gt: KittiObject, what: str, camera_centre: np.ndarray) -> KittiObject:
    """``box`` with the attribute ``what`` (one of :data:`SUBSTITUTIONS`) taken from ``gt``.

    ``camera_centre``: camera 2's centre in the rectified camera 0 frame (metres), -K^-1 P2[:, 3]
    (KITTI: about (-0.06, 0, 0)); the rays of ``depth`` and ``all_but_depth`` start there.
    """
    c, cg = _centre(box), _centre(gt)
    if what == "none":
        return box
    if what == "depth":
        return _with_centre(box, slide_along_ray(c, cg[2], camera_centre), box.dims, box.ry)
    if what == "location":
        return dataclasses.replace(box, location=gt.location.copy(),
                                   alpha=float(ry_to_alpha(box.ry, gt.location[0], gt.location[2])))
    if what == "dims":
        return _with_centre(box, c, gt.dims, box.ry)
    if what == "heading":
        return _with_centre(box, c, box.dims, gt.ry)
    if what == "all_but_depth":
        return _with_centre(box, slide_along_ray(cg, c[2], camera_centre), gt.dims, gt.ry)
    raise ValueError(f"unknown substitution {what!r}; expected one of {SUBSTITUTIONS}")


def camera_centres(calib_dir, names) -> dict[str, np.ndarray]:
    """Camera 2's centre in the rectified camera 0 frame (metres), -K^-1 P2[:, 3], per frame name
    from ``calib_dir/<name>.txt`` (KITTI calib files)."""
    from pathlib import Path

    from plot_train.data.kitti.calib import read_calib_file

    return {n: -read_calib_file(Path(calib_dir) / f"{n}.txt").p2_offset for n in names}


def match_to_ground_truth(boxes: list[KittiObject], gt: list[KittiObject], min_iou: float = 0.5) -> list[int | None]:
    """For each box, the index of the ground truth of the same class (case-insensitive) with the
    largest 2D IoU (image pixels) if that IoU is >= ``min_iou``, else None. Several boxes may take
    one ground truth (duplicates stay duplicates)."""
    out: list[int | None] = [None] * len(boxes)
    if not boxes or not gt:
        return out
    ious = iou_2d(np.array([b.bbox for b in boxes]), np.array([g.bbox for g in gt]))
    same = np.array([[b.type.lower() == g.type.lower() for g in gt] for b in boxes])
    ious = np.where(same, ious, -1.0)
    for i, row in enumerate(ious):
        j = int(row.argmax())
        if row[j] >= min_iou:
            out[i] = j
    return out


def oracle_sets(gt: Mapping[str, list[KittiObject]], boxes: Mapping[str, list[KittiObject]],
                camera_centres: Mapping[str, np.ndarray] | None = None, *, min_iou: float = 0.5,
                substitutions: tuple[str, ...] = SUBSTITUTIONS) -> dict[str, dict[str, list[KittiObject]]]:
    """{substitution: {frame id: boxes}} for the frames of ``gt``: each frame's matched boxes
    (:func:`match_to_ground_truth`) with that substitution, the others unchanged.
    ``camera_centres``: per frame id, as in :func:`substitute` (missing: the rectified origin)."""
    out: dict[str, dict[str, list[KittiObject]]] = {s: {} for s in substitutions}
    for fid, g in gt.items():
        frame_boxes = list(boxes.get(fid, []))
        cam = np.zeros(3) if camera_centres is None else np.asarray(camera_centres.get(fid, np.zeros(3)), np.float64)
        match = match_to_ground_truth(frame_boxes, g, min_iou)
        for s in substitutions:
            out[s][fid] = [b if m is None else substitute(b, g[m], s, cam) for b, m in zip(frame_boxes, match)]
    return out


def oracle_ap(gt: Mapping[str, list[KittiObject]], boxes: Mapping[str, list[KittiObject]],
              camera_centres: Mapping[str, np.ndarray] | None = None, *, classes: tuple[str, ...] = ("Car",),
              iou_thresholds: tuple[float, ...] = (0.5, 0.3), min_iou: float = 0.5) -> dict[str, dict]:
    """{substitution: AP JSON (the evaluate command's layout)} of ``boxes`` against ``gt``, KITTI
    AP unchanged (:func:`plot_train.eval.kitti_ap.evaluate_frames`)."""
    from plot_train.eval.kitti_ap import evaluate_frames

    sets = oracle_sets(gt, boxes, camera_centres, min_iou=min_iou)
    return {s: evaluate_frames(dict(gt), d, tuple(classes), tuple(iou_thresholds)).to_json() for s, d in sets.items()}


def oracle_table(results: Mapping[str, Mapping[str, dict]], cls: str = "Car", ious: tuple[str, ...] = ("0.5", "0.3")) -> str:
    """Markdown: per source (e.g. raw labels, detector) and IoU, the AP_3D Moderate (R40, %) with
    each substitution. ``results``: {source name: :func:`oracle_ap` output}."""
    from plot_train.eval.seed_stats import triple_of
    from plot_train.report import markdown_table

    rows = []
    for name, by_sub in results.items():
        for iou in ious:
            cells = []
            for s in SUBSTITUTIONS:
                t = triple_of(by_sub[s], cls, "3d", iou) if s in by_sub else None
                cells.append("-" if not t or t[1] is None else f"{t[1]:.2f}")
            rows.append([f"{name} ({cls})", iou, *cells])
    return markdown_table(["AP_3D Mod. with the matched boxes' ... from the ground truth", "IoU", *SUBSTITUTIONS], rows)
