"""The validation worlds of the ablation bench and their ground truth as LabelSets.

Worlds are written once into a cache folder named after their settings (seed, frames, size,
objects) and reused by every table and run; a world is written into a temporary folder and renamed
when complete, so an interrupted run never leaves a half world that a later run would trust.

Evaluation frames are named ``<world tag>/<sequence>/<frame:06d>``. KITTI's difficulty limits are
in pixels at 375 rows (MIN_HEIGHT 40 / 25 / 25 px); our worlds render at ``height`` rows, so the
2D boxes of both ground truth and labels are rescaled by 375 / height before evaluation
(``kitti_scaled``): the difficulty of an object then means what it means on KITTI.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

KITTI_ROWS = 375.0


@dataclass
class BenchSequence:
    """One validation sequence: its world folder, a tag naming the world, frames and truth."""

    root: Path
    tag: str
    name: str
    frames: list  # list[Frame], K exact
    truth: object  # SequenceTruth
    world_seed: int = 0

    def frame_name(self, t: int) -> str:
        return f"{self.tag}/{self.name}/{t:06d}"

    def noise_seed(self, perception_seed: int) -> int:
        """The sim backends' seed for this sequence. They key their noise by (seed, sequence name,
        frame) and every world names its sequences 0000, 0001, ...: with one seed for all worlds,
        sequence 0000 of every world would get the same noise fields, scale bias and focal error.
        So each world adds its own seed."""
        return int(perception_seed) + int(self.world_seed)


def _world_key(seed: int, sequences: int, config_dict: dict) -> str:
    blob = json.dumps({"seed": seed, "sequences": sequences, "config": config_dict}, sort_keys=True)
    return hashlib.sha1(blob.encode()).hexdigest()[:10]


def ensure_world(cache: Path, seed: int, sequences: int, *, frames: int, width: int, height: int,
                 n_objects: int, log=None) -> Path:
    """The folder of a synthetic world with these settings under ``cache``, written if missing."""
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world

    wcfg = WorldConfig(width=int(width), height=int(height), frames=int(frames), n_objects=int(n_objects))
    key = _world_key(int(seed), int(sequences), wcfg.to_dict())
    final = Path(cache) / f"seed{seed}-{key}"
    if (final / "world.json").is_file():
        return final
    tmp = Path(cache) / f".tmp-{final.name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    if log:
        log(f"writing synthetic world seed {seed} ({sequences} x {frames} frames, {width}x{height}, "
            f"{n_objects} objects) -> {final}")
    write_world(tmp, sequences=int(sequences), seed=int(seed), config=wcfg, log=None)
    try:
        os.rename(tmp, final)
    except OSError:
        # another run finished the same world first: theirs is as good as ours
        shutil.rmtree(tmp, ignore_errors=True)
        if not (final / "world.json").is_file():
            raise
    return final


def load_bench(cache: Path, seeds, sequences: int, *, frames: int, width: int, height: int, n_objects: int,
               log=None) -> list[BenchSequence]:
    """Every sequence of the worlds of ``seeds`` (written if missing), in seed then name order."""
    from plot_train.data.synthetic.loader import list_sequences, load_synthetic_sequence

    out = []
    for seed in seeds:
        root = ensure_world(cache, int(seed), sequences, frames=frames, width=width, height=height,
                            n_objects=n_objects, log=log)
        for name in list_sequences(root):
            fr, gt = load_synthetic_sequence(root, name)
            out.append(BenchSequence(root=root, tag=f"s{seed}", name=name, frames=fr, truth=gt, world_seed=int(seed)))
    return out


def ground_truth(seqs: list[BenchSequence]):
    """(LabelSet of every labeled object and DontCare region of every frame, moving (N,) bool,
    frame names). ``moving`` is the world's per-agent flag (False for DontCare rows)."""
    from plot_train.eval.labelset import LabelSet

    frames, names, moving = [], [], []
    for s in seqs:
        gt = s.truth
        flag = {int(tid): bool(m) for tid, m in zip(gt.track_ids, gt.moving)}
        for t in range(gt.frames):
            rows = gt.labels.get(t, [])
            frames.append([o for _, o in rows])
            moving.extend(flag.get(int(tid), False) for tid, _ in rows)
            names.append(s.frame_name(t))
    return LabelSet.from_objects(frames, names), np.array(moving, bool), names


def kitti_scaled(ls, height: int):
    """A copy of LabelSet ``ls`` with 2D boxes rescaled from ``height`` rows to KITTI's 375."""
    from plot_train.eval.labelset import LabelSet

    f = KITTI_ROWS / float(height)
    return LabelSet(ls.frame, ls.type, ls.truncated, ls.occluded, ls.alpha, ls.bbox * f, ls.box7, ls.score,
                    list(ls.frame_names))
