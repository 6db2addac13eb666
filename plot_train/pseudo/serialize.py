"""WindowLabels <-> the JSON body of a cache entry (plain lists, KITTI label lines)."""

from __future__ import annotations

from plot_train.data.kitti.labels import format_label_line, parse_label_line
from plot_train.data.kitti.objects import KittiObject


def labels_to_body(labels, spec_identity: dict) -> dict:
    """A :class:`plot_train.plot.pipeline.WindowLabels` as a JSON-serialisable cache body.

    Objects are stored as KITTI label lines (the same text ``plot-train label`` writes), so an
    entry holds exactly what a label file would.
    """
    frames = []
    for t, fid in enumerate(labels.frame_ids):
        frames.append({
            "frame": int(fid),
            "lines": [format_label_line(o) for o in labels.objects[t]],
            "track_ids": [int(i) for i in labels.track_ids[t]],
            "motion": list(labels.motion[t]),
            "flags": [list(f) for f in labels.flags[t]],
        })
    return {
        "window": spec_identity,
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
