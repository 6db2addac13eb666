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
from collections.abc import Callable
from pathlib import Path
from typing import Any


class Job:
    """One window to label and where its labels go. ``kind`` is 'sequence' or 'keyframe'.

    ``load()`` decodes the Window; ``frame_names`` are the label file stems, one per window frame
    ('sequence') or the keyframe's alone ('keyframe'); ``seq_index`` orders a sequence's windows.
    """

    def __init__(self, name: str, kind: str, sequence: str, load: Callable[[], Any], label_dir: Path,
                 frame_names: list[str], seq_index: int = 0, keyframe: int | None = None):
        self.name, self.kind, self.sequence, self.load = name, kind, sequence, load
        self.label_dir, self.frame_names, self.seq_index, self.keyframe = label_dir, frame_names, seq_index, keyframe


def spans(n: int, size: int) -> list[tuple[int, int]]:
    """Non-overlapping window spans (plot_train.data.loaders.windows policy)."""
    from plot_train.data.loaders.windows import window_spans

    return window_spans(n, size, min_last=min(5, size))


# ---------------------------------------------------------------------------------- synthetic world
def synthetic_jobs(args: argparse.Namespace, size: int, out: Path) -> list[Job]:
    """Jobs on a synthetic world (``plot-train synth`` output): raw sequences or its object layout."""
    from plot_train.data.synthetic.loader import keyframe_window, list_sequences, load_truth, object_mapping

    root = Path(args.data)
    jobs = []
    if args.layout == "kitti-object":
        for i in range(len(object_mapping(root))):
            jobs.append(Job(f"object_{i:06d}", "keyframe", "object", (lambda i=i: keyframe_window(root, i, size)),
                            out / "training" / "label_2", [f"{i:06d}"]))
        return jobs
    for s in list_sequences(root):
        n = load_truth(root, s).frames
        for wi, (a, b) in enumerate(spans(n, size)):
            jobs.append(Job(f"{s}_{a:06d}", "sequence", s, (lambda s=s, a=a, b=b: _synthetic_window(root, s, a, b)),
                            out / "sequences" / s / "label_2", [f"{t:06d}" for t in range(a, b)], wi))
    return jobs


def _synthetic_window(root, s, a, b):
    from plot_train.data.frames import Window
    from plot_train.data.synthetic.loader import load_synthetic_sequence

    frames, _ = load_synthetic_sequence(root, s, list(range(a, b)))
    return Window(s, frames)


# ---------------------------------------------------------------------------------- real sequences
def open_real_sequences(args: argparse.Namespace) -> list:
    """FrameSequences of a real layout (kitti-raw, kitti-tracking, kitti360, video) from the flags."""
    from plot_train.data.loaders import open_sequences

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
    split = args.split or "training"  # kitti360: "test" selects sequence 0010, anything else the train split
    try:
        seqs = open_sequences(args.layout, args.data, sequences=args.sequences or None, split=split, **kwargs)
    except (FileNotFoundError, ValueError) as exc:
        raise SystemExit(f"plot-train label: --layout {args.layout} --data {args.data}: {exc}") from None
    if not seqs:
        raise SystemExit(f"plot-train label: no sequences found in {args.data} for --layout {args.layout}")
    return seqs


def sequence_jobs(seqs: list, size: int, out: Path) -> list[Job]:
    """Non-overlapping windows of loaded FrameSequences; labels under OUT/<sequence>/label_2."""
    jobs = []
    for seq in seqs:
        for wi, (a, b) in enumerate(spans(len(seq), size)):
            ids = seq.frame_ids[a:b]
            jobs.append(Job(f"{seq.name}_{ids[0]:06d}", "sequence", seq.name,
                            (lambda seq=seq, a=a, b=b: seq.window(a, b)), out / seq.name / "label_2",
                            [f"{t:06d}" for t in ids], wi))
    return jobs


# ---------------------------------------------------------------------------------- real KITTI object
def _first_dir(cands: list[Path]) -> Path | None:
    return next((c for c in cands if c.is_dir()), None)


def kitti_object_source(args: argparse.Namespace, size: int):
    """KittiObjectAdjacent over --raw / --mapping (or the folders derived from --data, module docstring)."""
    from plot_train.data.loaders.kitti_object import KittiObjectAdjacent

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
        return KittiObjectAdjacent.from_mapping_dir(raw_root=raw, mapping_dir=mapping, size=size)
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


def kitti_object_jobs(source, indices: list[int], out: Path) -> list[Job]:
    """One keyframe job per object frame; its labels go to OUT/training/label_2/NNNNNN.txt."""
    return [Job(f"object_{i:06d}", "keyframe", "object", (lambda i=i: source.window(i)),
                out / "training" / "label_2", [f"{i:06d}"]) for i in indices]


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
def video_intrinsics(seqs: list, depth, depth_name: str, given: bool) -> str:
    """Settle K of video sequences; returns the summary line saying where K came from.

    Given (--intrinsics / --k-file) wins; else a depth model that estimates K (unidepth, moge) sets
    the median K of a few frames on every record (depth_models.estimate_sequence_intrinsics); else the
    loader's stated default guess stays (f = 1.2 max(W, H), principal point at the centre).
    """
    import numpy as np

    from plot_train.perception.registry import DEPTHS

    lines = []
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
            K = estimate_sequence_intrinsics(depth, seq.frames(picks))
            for r in seq.records:
                r.K = K.copy()
            seq.meta["intrinsics_source"] = f"estimated:{depth_name}"
            how = f"estimated by --depth {depth_name} (median of {len(picks)} frames)"
        lines.append(f"{seq.name}: fx {K[0, 0]:.1f} fy {K[1, 1]:.1f} cx {K[0, 2]:.1f} cy {K[1, 2]:.1f}, {how}")
    return "; ".join(lines)
