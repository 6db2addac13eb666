"""KITTI tracking labels (``label_02/SSSS.txt``): one object per line, keyed by frame and track.

Format (KITTI tracking devkit ``readme.txt``), whitespace-separated:
    frame track_id type truncated occluded alpha left top right bottom h w l x y z ry [score]
17 columns, an 18th for a score. track_id is -1 for DontCare. In tracking files ``truncated``
is an integer level (0, 1, 2) and ``occluded`` may be -1; both are kept as read (truncated as
a float). Frames, units and angles as in :mod:`plot_train.data.kitti.objects`.
Written with ``%.6f`` floats, like the dataset's own files, so real files round-trip exactly.
"""

from __future__ import annotations

import os

import numpy as np

from plot_train.data.atomic import atomic_write_text
from plot_train.data.kitti._parse import KittiFormatError, parse_float, parse_int, read_lines, where
from plot_train.data.kitti.objects import KittiObject

TRACKING_FIELDS = ("frame", "track_id", "type", "truncated", "occluded", "alpha", "left", "top",
                   "right", "bottom", "h", "w", "l", "x", "y", "z", "ry", "score")


def read_tracking_labels(path: str | os.PathLike) -> dict[int, list[tuple[int, KittiObject]]]:
    """``{frame: [(track_id, KittiObject), ...]}`` in file order; frames without objects are absent.

    Raises :class:`KittiFormatError` naming file, line and field for bad input.
    """
    out: dict[int, list[tuple[int, KittiObject]]] = {}
    for i, line in enumerate(read_lines(path), start=1):
        tok = line.split()
        if not tok:
            continue
        if len(tok) not in (17, 18):
            raise KittiFormatError(f"{where(path, i)}: expected 17 or 18 fields "
                                   f"(frame track_id type ... ry [score]), got {len(tok)}")
        frame = parse_int(tok[0], path, i, "frame")
        track = parse_int(tok[1], path, i, "track_id")
        v = {name: parse_float(t, path, i, name) for name, t in zip(TRACKING_FIELDS[5:], tok[5:])}
        obj = KittiObject(
            type=tok[2],
            truncated=parse_float(tok[3], path, i, "truncated"),
            occluded=parse_int(tok[4], path, i, "occluded"),
            alpha=v["alpha"],
            bbox=np.array([v["left"], v["top"], v["right"], v["bottom"]]),
            dims=np.array([v["h"], v["w"], v["l"]]),
            location=np.array([v["x"], v["y"], v["z"]]),
            ry=v["ry"],
            score=v.get("score"),
        )
        out.setdefault(frame, []).append((track, obj))
    return out


def write_tracking_labels(path: str | os.PathLike,
                          labels: dict[int, list[tuple[int, KittiObject]]]) -> None:
    """Write ``{frame: [(track_id, obj), ...]}`` as a KITTI tracking label file, atomically.

    Frames are written in increasing order, objects in list order. A score column is written
    for objects whose score is not None.
    """
    lines = []
    for frame in sorted(labels):
        for track, o in labels[frame]:
            if not o.type or any(ch.isspace() for ch in o.type):
                raise ValueError(f"frame {frame} track {track}: field 'type' = {o.type!r} must be one word")
            trunc = f"{int(o.truncated)}" if float(o.truncated).is_integer() else f"{o.truncated:.6f}"
            nums = [o.alpha, *o.bbox, *o.dims, *o.location, o.ry]
            if o.score is not None:
                nums.append(o.score)
            if not np.all(np.isfinite(nums)):
                raise ValueError(f"frame {frame} track {track}: non-finite number in {o}")
            lines.append(" ".join([str(int(frame)), str(int(track)), o.type, trunc, str(int(o.occluded))]
                                  + [f"{x:.6f}" for x in nums]))
    atomic_write_text(path, "".join(line + "\n" for line in lines))
