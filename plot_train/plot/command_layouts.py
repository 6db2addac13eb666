"""The windows ``plot-train label`` labels, per layout, and where their label files go.

    synthetic (raw layout)   OUT/sequences/SSSS/label_2/FFFFFF.txt      non-overlapping windows per sequence
    kitti-raw / -tracking / kitti360 / video
                             OUT/SSSS/label_2/FFFFFF.txt                non-overlapping windows per sequence
    kitti-object             OUT/training/label_2/NNNNNN.txt            one keyframe-centred window of --frames
                             (synthetic world or real KITTI)            raw frames per object frame; the
                                                                        keyframe's labels are written

Real KITTI object needs the raw drives (``--raw DIR``: DATE/DRIVE/image_02/data and the day's
calibration) and the devkit mapping (``--mapping DIR`` with train_mapping.txt and train_rand.txt).
When not given they are looked for under --data: ``raw/`` (or ``raw_data/``), and ``devkit/mapping``,
``mapping``, ``training/mapping``. The object frames labeled are those of ``--image-set NAME``
(ImageSets/NAME.txt), else those of ``training/image_2`` when it exists, else every mapped frame.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plot_train.plot.windows import (
    SequenceRef,
    WindowTask,
    kitti_object_tasks,
    sequence_tasks,
    synthetic_keyframe_tasks,
    synthetic_sequence_tasks,
)


@dataclass
class LabelPlan:
    """The windows of a ``plot-train label`` run and what its backends need to know of the data.

    ``tasks``: every window of the dataset (all shards), in order; ``synthetic``: the data is a
    synthetic world (its raw layout or its object layout); ``sequences``: the real FrameSequences
    (kitti-raw, -tracking, kitti360, video), else None; ``object_source``: the real KITTI object
    source (kitti-object), else None.
    """

    tasks: list[WindowTask]
    synthetic: bool
    sequences: list | None = None
    object_source: Any = None


def is_synthetic(args: argparse.Namespace) -> bool:
    """--data is a synthetic world (``--layout synthetic``, or a folder holding world.json)."""
    return args.layout == "synthetic" or (Path(args.data) / "world.json").is_file()


def plan_windows(args: argparse.Namespace, size: int) -> LabelPlan:
    """The windows of ``args.layout`` over ``args.data`` (module docstring) with ``size`` frames."""
    if is_synthetic(args):
        return LabelPlan(synthetic_tasks(args, size), True)
    if args.layout == "kitti-object":
        source, raw, mapping = kitti_object_source(args, size)
        indices = object_indices(args, len(source.mapping))
        return LabelPlan(kitti_object_tasks(raw, mapping, indices, size), False, object_source=source)
    seqs = open_real_sequences(args)
    return LabelPlan(real_sequence_tasks(args, seqs, size), False, sequences=seqs)


# ---------------------------------------------------------------------------------- synthetic world
def synthetic_tasks(args: argparse.Namespace, size: int) -> list[WindowTask]:
    """Tasks on a synthetic world (``plot-train synth`` output): raw sequences or its object layout."""
    from plot_train.data.synthetic.loader import object_mapping

    root = Path(args.data)
    if args.layout == "kitti-object":
        ids = [f"{i:06d}" for i in range(len(object_mapping(root)))]
        return list(synthetic_keyframe_tasks(root, ids, mode="keyframe", size=size).values())
    return synthetic_sequence_tasks(root, size)


# ---------------------------------------------------------------------------------- real sequences
def _sequence_options(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    """(split, loader keywords) of a real layout from the flags."""
    kwargs: dict[str, Any] = {}
    if args.layout == "video":
        if args.intrinsics is not None:
            kwargs["intrinsics"] = tuple(args.intrinsics)
        if args.k_file:
            if args.intrinsics is not None:
                raise SystemExit("plot-train label: give --intrinsics or --k-file, not both")
            kwargs["k_file"] = args.k_file
        if args.fps:
            kwargs["fps"] = args.fps
    elif args.intrinsics is not None or args.k_file:
        raise SystemExit(f"plot-train label: --intrinsics / --k-file apply to --layout video; {args.layout} "
                         f"reads its calibration files")
    return args.split or "training", kwargs  # kitti360: "test" selects sequence 0010, else the train split


def open_real_sequences(args: argparse.Namespace) -> list:
    """FrameSequences of a real layout (kitti-raw, kitti-tracking, kitti360, video) from the flags."""
    from plot_train.data.loaders import open_sequences

    split, kwargs = _sequence_options(args)
    try:
        seqs = open_sequences(args.layout, args.data, sequences=args.sequences or None, split=split, **kwargs)
    except (FileNotFoundError, ValueError) as exc:
        raise SystemExit(f"plot-train label: --layout {args.layout} --data {args.data}: {exc}") from None
    if not seqs:
        raise SystemExit(f"plot-train label: no sequences found in {args.data} for --layout {args.layout}")
    return seqs


def real_sequence_tasks(args: argparse.Namespace, seqs: list, size: int) -> list[WindowTask]:
    """Non-overlapping windows of the opened sequences; labels under OUT/<sequence>/label_2."""
    split, kwargs = _sequence_options(args)
    refs = [SequenceRef(args.layout, str(args.data), seq.name, split, tuple(sorted(kwargs.items()))) for seq in seqs]
    return sequence_tasks(seqs, refs, size)


# ---------------------------------------------------------------------------------- real KITTI object
def _first_dir(cands: list[Path]) -> Path | None:
    return next((c for c in cands if c.is_dir()), None)


def kitti_object_source(args: argparse.Namespace, size: int) -> tuple[Any, Path, Path]:
    """(KittiObjectAdjacent, raw root, mapping folder) from --raw / --mapping (or the folders derived from
    --data, module docstring)."""
    from plot_train.plot import windows

    data = Path(args.data)
    raw = Path(args.raw) if args.raw else _first_dir([data / "raw", data / "raw_data", data / "kitti_raw"])
    mapping = Path(args.mapping) if args.mapping else _first_dir(
        [data / "devkit" / "mapping", data / "mapping", data / "training" / "mapping", data / "devkit_object" / "mapping"])
    if raw is None:
        raise SystemExit(f"plot-train label: --layout kitti-object on real KITTI needs the raw drives: pass --raw DIR "
                         f"(DATE/DRIVE/image_02/data + the day's calib_*.txt; not found as {data}/raw)")
    if mapping is None:
        raise SystemExit(f"plot-train label: --layout kitti-object needs the devkit mapping: pass --mapping DIR "
                         f"(train_mapping.txt, train_rand.txt; not found under {data}/devkit/mapping or {data}/mapping)")
    try:
        return windows.kitti_object_source(raw, mapping, size), raw, mapping
    except (FileNotFoundError, ValueError) as exc:
        raise SystemExit(f"plot-train label: kitti-object (--raw {raw} --mapping {mapping}): {exc}") from None


def object_indices(args: argparse.Namespace, n_mapped: int) -> list[int]:
    """The object frames to label (module docstring), clipped to the mapped range."""
    from plot_train.data.loaders.kitti_object import KittiObjectSet

    data = Path(args.data)
    if args.image_set or (data / "training" / "image_2").is_dir():
        try:
            objs = KittiObjectSet(data, "training")
            idx = objs.image_set(args.image_set) if args.image_set else objs.indices
        except FileNotFoundError as exc:
            raise SystemExit(f"plot-train label: {exc}") from None
    else:
        idx = list(range(n_mapped))
    return [i for i in idx if 0 <= i < n_mapped]


def object_drives(source, indices: list[int]) -> list:
    """The raw drives (FrameSequences) the windows of ``indices`` read: for the lidar depth backend."""
    seen, out = set(), []
    for i in indices:
        ref = source.raw_ref(i)
        if (ref.date, ref.drive) not in seen:
            seen.add((ref.date, ref.drive))
            try:
                out.append(source.drive(ref))
            except (FileNotFoundError, ValueError) as exc:
                raise SystemExit(f"plot-train label: object frame {i:06d} -> raw drive {ref.date}/{ref.drive}: "
                                 f"{exc}") from None
    return out


# ---------------------------------------------------------------------------------- video intrinsics
def video_intrinsics(seqs: list, depth, depth_name: str, given: bool) -> tuple[str, dict]:
    """Settle K of video sequences: (the summary line saying where K came from, {sequence: estimated K}).

    Given (--intrinsics / --k-file) wins; else a depth model that estimates K (unidepth, moge) gives
    the median K of a few frames (depth_models.estimate_sequence_intrinsics), which the caller sets on
    the sequence's windows (plot_train.plot.windows.with_intrinsics); else the loader's stated
    default guess stays (f = 1.2 max(W, H), principal point at the centre).
    """
    import numpy as np

    from plot_train.perception.registry import DEPTHS

    lines, estimated = [], {}
    for seq in seqs:
        src = seq.meta.get("intrinsics_source", "unknown")
        if given or not DEPTHS.get(depth_name).estimates_intrinsics:
            K = np.asarray(seq.records[0].K)
            how = "given" if given else f"loader default guess ({src}): pass --intrinsics or --k-file, or use " \
                                        f"--depth unidepth|moge to estimate"
        else:
            from plot_train.perception.depth_models import estimate_sequence_intrinsics

            n = len(seq)
            picks = sorted(set(np.linspace(0, n - 1, min(5, n)).round().astype(int).tolist()))
            K = estimated[seq.name] = estimate_sequence_intrinsics(depth, seq.frames(picks))
            how = f"estimated by --depth {depth_name} (median of {len(picks)} frames)"
        lines.append(f"{seq.name}: fx {K[0, 0]:.1f} fy {K[1, 1]:.1f} cx {K[0, 2]:.1f} cy {K[1, 2]:.1f}, {how}")
    return "; ".join(lines), estimated
