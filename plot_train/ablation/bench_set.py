"""The validation worlds of the ablation bench and their ground truth as LabelSets.

Worlds are written once into a cache folder named after their settings (procedural: scene, seed,
frames, size, objects or density; replayed: the KITTI sequence, the content of its label / oxts /
calib files, frames, size) and reused by every table and run; a world is written into a temporary folder and renamed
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


def replay_source_digest(tracking_dir: str | Path, sequence: str) -> str:
    """SHA-1 of the KITTI tracking files a replay reads (label_02, oxts, calib of ``sequence``), so a
    cached replay is keyed by its source's content, not by where the data happens to live."""
    h = hashlib.sha1()
    for kind in ("label_02", "oxts", "calib"):
        path = Path(tracking_dir) / kind / f"{sequence}.txt"
        if not path.is_file():
            raise FileNotFoundError(f"replay: no {kind} file {path}")
        h.update(kind.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def replay_key(sequence: str, frames: int, seed: int, source_digest: str, config_dict: dict) -> str:
    """Cache key of a replayed world: what is replayed (sequence, frames, the source's content), the
    seed and every WorldConfig field; never equal to a procedural world's (``_world_key``)."""
    blob = json.dumps({"replay": sequence, "frames": frames, "seed": seed, "source": source_digest,
                       "config": config_dict}, sort_keys=True)
    return hashlib.sha1(blob.encode()).hexdigest()[:10]


def _write_once(final: Path, write, what: str, log=None) -> Path:
    """``final`` if complete, else ``write(tmp)`` into a temporary sibling renamed to ``final``."""
    if (final / "world.json").is_file():
        return final
    tmp = final.parent / f".tmp-{final.name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    if log:
        log(f"writing {what} -> {final}")
    write(tmp)
    try:
        os.rename(tmp, final)
    except OSError:
        # another run finished the same world first: theirs is as good as ours
        shutil.rmtree(tmp, ignore_errors=True)
        if not (final / "world.json").is_file():
            raise
    return final


def ensure_world(cache: Path, seed: int, sequences: int, *, frames: int, width: int, height: int,
                 n_objects: int, log=None, scene: str = "classic", density: float = 1.0) -> Path:
    """The folder of a procedural synthetic world with these settings under ``cache``, written if
    missing. ``scene`` "classic" (``n_objects`` agents; the timing and standalone worlds) or
    "dense" (KITTI-like traffic at ``density``); the scene is part of the key (``WorldConfig.to_dict``),
    so a classic world is never reused for a dense one."""
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world

    wcfg = WorldConfig(width=int(width), height=int(height), frames=int(frames), n_objects=int(n_objects),
                       scene=scene, density=float(density))
    key = _world_key(int(seed), int(sequences), wcfg.to_dict())
    name = f"seed{seed}-{key}" if scene == "classic" else f"{scene}-seed{seed}-{key}"
    what = (f"synthetic {scene} world seed {seed} ({sequences} x {frames} frames, {width}x{height}, "
            + (f"{n_objects} objects)" if scene == "classic" else f"density {density})"))
    return _write_once(Path(cache) / name, lambda tmp: write_world(tmp, sequences=int(sequences), seed=int(seed),
                                                                    config=wcfg, log=None), what, log)


def ensure_replay_world(cache: Path, tracking_dir: str | Path, sequence: str, *, frames: int, width: int,
                        height: int, seed: int, log=None) -> Path:
    """The folder of a world replaying frames 0 .. ``frames`` - 1 of KITTI tracking ``sequence``
    (``plot-train synth --replay-kitti-tracking``) at ``width`` x ``height`` px, written if missing.
    Its occlusion levels follow the dense scene's rule (KITTI's annotators, WorldConfig.OCCLUSION_RULES)."""
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world

    wcfg = WorldConfig(width=int(width), height=int(height), frames=int(frames), scene="dense")
    digest = replay_source_digest(tracking_dir, sequence)
    key = replay_key(sequence, int(frames), int(seed), digest, wcfg.to_dict())
    what = f"KITTI tracking {sequence} replayed ({frames} frames, {width}x{height})"
    return _write_once(Path(cache) / f"replay{sequence}-{key}",
                       lambda tmp: write_world(tmp, sequences=1, seed=int(seed), config=wcfg, log=None,
                                               replay=(tracking_dir, [sequence]), replay_frames=int(frames)),
                       what, log)


def load_bench(cache: Path, seeds, sequences: int, *, frames: int, width: int, height: int, n_objects: int,
               log=None, scene: str = "classic", density: float = 1.0) -> list[BenchSequence]:
    """Every sequence of the procedural worlds of ``seeds`` (written if missing), in seed then name order."""
    from plot_train.data.synthetic.loader import list_sequences, load_synthetic_sequence

    out = []
    for seed in seeds:
        root = ensure_world(cache, int(seed), sequences, frames=frames, width=width, height=height,
                            n_objects=n_objects, log=log, scene=scene, density=density)
        for name in list_sequences(root):
            fr, gt = load_synthetic_sequence(root, name)
            out.append(BenchSequence(root=root, tag=f"s{seed}", name=name, frames=fr, truth=gt, world_seed=int(seed)))
    return out


def load_replays(cache: Path, replay, *, width: int, height: int, log=None) -> list[BenchSequence]:
    """The replayed sequences of ``replay`` (config.ReplaySpec), written if missing, in its order.

    Tagged ``kitti`` (frame names ``kitti/<NNNN>/<frame>``); their truth is the replayed KITTI
    objects in the synthetic camera frame. World seed (perception noise) = replay.seed + NNNN."""
    from plot_train.data.synthetic.loader import load_synthetic_sequence

    out = []
    for name in replay.sequences:
        root = ensure_replay_world(cache, replay.path(), name, frames=replay.frames, width=width, height=height,
                                   seed=replay.seed, log=log)
        fr, gt = load_synthetic_sequence(root, name)
        out.append(BenchSequence(root=root, tag="kitti", name=name, frames=fr, truth=gt,
                                 world_seed=int(replay.seed) + int(name)))
    return out


def load_validation_set(cache: Path, spec, log=None) -> list[BenchSequence]:
    """The whole validation set of ``spec`` (config.WorldSpec): its procedural worlds, then its replays."""
    seqs = load_bench(cache, spec.seeds, spec.sequences_per_seed, frames=spec.frames, width=spec.width,
                      height=spec.height, n_objects=spec.n_objects, log=log, scene=spec.scene,
                      density=spec.density) if spec.seeds else []
    return seqs + load_replays(cache, spec.replay, width=spec.width, height=spec.height, log=log)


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
