"""How KITTI-like a set of labeled keyframes is: the realism figures of issue 15.

Figures of a list of frames (each a list of :class:`KittiObject`, KITTI ``label_2`` rows):
    car_occlusion   shares (%) of Car rows at occlusion level 0 / 1 / 2 / 3
    objects         mean labeled (non-DontCare) objects per frame
    car_depth       median z (m, camera frame) of Car rows
    ped_height      median 2D box height of Pedestrian rows, px at KITTI's 375 rows (a world
                    rendered at H rows is rescaled by 375 / H, as the ablation bench does)

The same function reads KITTI's own labels (``kitti_object_labels/label_2.tar.gz``, read with
tarfile) and a synthetic world's keyframes (``DIR/object/training/label_2``), so both sides of a
comparison are computed one way.
"""

from __future__ import annotations

import tarfile
from pathlib import Path

import numpy as np

from plot_train.data.kitti.labels import parse_label_line, read_label_file
from plot_train.data.kitti.objects import KittiObject

KITTI_ROWS = 375.0
# the targets of issue 15 around KITTI's figures (object training labels, all 7,481 frames)
TOLERANCE = {"car_occlusion_points": 10.0, "objects": (4.0, 9.0), "car_depth": (20.0, 30.0), "ped_height_rel": 0.30}


def realism(frames: list[list[KittiObject]], rows: float = KITTI_ROWS) -> dict:
    """The realism figures (module docstring) of ``frames`` rendered at ``rows`` image rows."""
    cars = [o for f in frames for o in f if o.type == "Car"]
    peds = [o for f in frames for o in f if o.type == "Pedestrian"]
    occ = np.array([o.occluded for o in cars], int)
    heights = np.array([o.bbox[3] - o.bbox[1] for o in peds], float) * (KITTI_ROWS / rows)
    return {
        "frames": len(frames),
        "cars": len(cars),
        "pedestrians": len(peds),
        "car_occlusion": [float(100 * np.mean(occ == k)) if len(occ) else float("nan") for k in range(4)],
        "objects": float(np.mean([sum(o.type != "DontCare" for o in f) for f in frames])) if frames else float("nan"),
        "car_depth": float(np.median([o.location[2] for o in cars])) if cars else float("nan"),
        "ped_height": float(np.median(heights)) if len(heights) else float("nan"),
    }


def kitti_label_frames(tar_path: str | Path) -> list[list[KittiObject]]:
    """Every frame of KITTI's ``label_2.tar.gz`` (members ``*.txt``), in member-name order."""
    out = []
    with tarfile.open(tar_path) as tf:
        members = sorted((m for m in tf if m.isfile() and m.name.endswith(".txt")), key=lambda m: m.name)
        for m in members:
            text = tf.extractfile(m).read().decode("utf-8")
            out.append([parse_label_line(line, f"{tar_path}:{m.name}", i + 1)
                        for i, line in enumerate(text.splitlines()) if line.strip()])
    return out


def world_label_frames(world: str | Path) -> tuple[list[list[KittiObject]], int]:
    """The keyframes of a synthetic world (``object/training/label_2``) and its image rows."""
    import json

    world = Path(world)
    rows = int(json.loads((world / "world.json").read_text())["config"]["height"])
    files = sorted((world / "object" / "training" / "label_2").glob("*.txt"))
    return [read_label_file(p) for p in files], rows


def world_sequence_frames(world: str | Path) -> tuple[list[list[KittiObject]], int]:
    """Every frame of every sequence of a synthetic world (``sequences/*/label_02.txt``) and its
    image rows: any frame could be a keyframe, and all of them give steadier figures than the
    keyframes alone."""
    import json

    from plot_train.data.kitti.tracking import read_tracking_labels
    from plot_train.data.synthetic.loader import list_sequences

    world = Path(world)
    rows = int(json.loads((world / "world.json").read_text())["config"]["height"])
    out = []
    for name in list_sequences(world):
        labels = read_tracking_labels(world / "sequences" / name / "label_02.txt")
        n = len((world / "sequences" / name / "poses.txt").read_text().splitlines())
        out += [[o for _, o in labels.get(t, [])] for t in range(n)]
    return out, rows


def rendered_frames(world, stride: int = 1) -> list[list[KittiObject]]:
    """The labeled objects (``label_2`` rows, DontCare included) of every ``stride``-th frame of a
    :class:`~plot_train.data.synthetic.world.World`, rendered and annotated as the writer does,
    without writing anything (a quick look at a world's figures: realism(frames, world.config.height))."""
    from plot_train.data.synthetic.annotate import annotate_frame, truth_to_objects
    from plot_train.data.synthetic.render import Renderer

    renderer = Renderer(world, threads=world.config.threads)
    out = []
    for t in range(0, world.frames, stride):
        truth = annotate_frame(world, renderer, t, renderer.render(t))
        out.append([o for _, o in truth_to_objects(world, truth)])
    return out


def within_targets(ours: dict, kitti: dict) -> dict[str, bool]:
    """Which of issue 15's targets ``ours`` meets against ``kitti`` (TOLERANCE)."""
    pts = TOLERANCE["car_occlusion_points"]
    lo_n, hi_n = TOLERANCE["objects"]
    lo_d, hi_d = TOLERANCE["car_depth"]
    return {
        **{f"car_occlusion_{k}": abs(ours["car_occlusion"][k] - kitti["car_occlusion"][k]) <= pts for k in range(3)},
        "objects": lo_n <= ours["objects"] <= hi_n,
        "car_depth": lo_d <= ours["car_depth"] <= hi_d,
        "ped_height": abs(ours["ped_height"] / kitti["ped_height"] - 1.0) <= TOLERANCE["ped_height_rel"],
    }
