"""Several training seeds on the same labels, resumable: the runs behind ``--seeds N``.

A seed is the config's top-level ``seed``: it seeds the detector's initialisation
(``seed_everything``), the training data order (the DataLoader's generator) and the augmentation
draws (``(seed, epoch, index)``). The PLOT labels do not depend on it, so they are made once and
every seed trains on the same ones. Seed ``i`` of ``N`` is ``cfg.seed + i``, so ``--seeds 1`` is
the single run of the config as it stands.

Each finished run leaves ``<run folder>/result.json``: its validation AP, the checkpoint, the
validation predictions (KITTI label lines) and a key (a hash of everything the run depends on:
its config with that seed, and for a self-training round the merge rule and the rounds before it).
A later call with the same key takes the result from disk and does not train again, so an
interrupted multi-seed run resumes at the first unfinished seed (that seed starts over: a
half-finished run is not continued, so that its result does not depend on where it stopped).
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


def seed_values(base: int, n: int) -> list[int]:
    """The seeds of ``--seeds n``: ``base, base + 1, ..., base + n - 1``."""
    if n < 1:
        raise ValueError(f"--seeds must be >= 1, got {n}")
    return [int(base) + i for i in range(n)]


def run_key(*parts: Any) -> str:
    """A short hash of ``parts`` (plain JSON values: config dicts, rule, round index, a parent key)."""
    text = json.dumps(parts, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def round_dir(out: Path, seed: int, round_index: int) -> Path:
    """The run folder of one seed's round: ``OUT/seed_<seed>/round_<r>`` (the standalone comparison
    is round 0 of self-training: the same folder and key, so either command reuses the other's runs)."""
    return Path(out) / f"seed_{seed}" / f"round_{round_index}"


def round_key(round_index: int, cfg_dict: dict, rule: dict | None = None, parent: str | None = None) -> str:
    """The key of one round's run: its config (with its seed and epochs); for a round after the
    first, the merge rule and the previous round's key too (its labels come from that run)."""
    if round_index == 0:
        return run_key("round", 0, cfg_dict)
    return run_key("round", round_index, cfg_dict, rule, parent)


def load_result(run_dir: Path, key: str) -> dict | None:
    """The finished result in ``run_dir/result.json`` if its key is ``key`` (else None: train again)."""
    path = Path(run_dir) / "result.json"
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        log.warning("%s: unreadable, the run is trained again", path)
        return None
    if data.get("key") != key:
        log.info("%s: made with other settings (key %s, now %s); trained again", path, data.get("key"), key)
        return None
    return data


def save_result(run_dir: Path, key: str, result: dict) -> dict:
    """Write ``result`` (plain JSON) with ``key`` to ``run_dir/result.json`` atomically; returns it."""
    from plot_train.data.atomic import atomic_write_json

    data = {"key": key, **result}
    atomic_write_json(Path(run_dir) / "result.json", data)
    return data


@dataclass(frozen=True)
class ValFrames:
    """What every run is scored on: validation frame ids, their ground truth (frame id -> objects),
    the classes and IoU thresholds of the table."""

    ids: list[str]
    ground_truth: dict
    classes: tuple[str, ...]
    ious: tuple[float, ...]


def train_scored(cfg, run_dir: Path, key: str, *, labels, val: ValFrames, init_from: str | Path | None = None,
                 progress: bool | None = None, need_checkpoint: bool = False) -> dict:
    """One run, or its result from disk: train on ``labels`` (frame id -> objects) from ``init_from``
    (None: the config's initialisation), predict the validation frames with the last epoch's
    weights, score them as written (:func:`scored_as_written`). Returns ``{"key", "seed", "val": AP
    JSON, "checkpoint", "seconds", "predictions": {frame id: [KITTI label line, ...]}, "resumed":
    bool}``. ``need_checkpoint``: a result from disk whose checkpoint is gone is trained again (a
    next round starts from it)."""
    from plot_train.eval.kitti_ap import evaluate_frames
    from plot_train.train import runner

    done = load_result(run_dir, key)
    if done is not None and need_checkpoint and not (done.get("checkpoint") and Path(done["checkpoint"]).is_file()):
        log.info("%s: finished before but its checkpoint %s is gone; trained again", run_dir, done.get("checkpoint"))
        done = None
    if done is not None:
        log.info("%s: finished before (seed %s), not trained again", run_dir, done.get("seed"))
        return {**done, "resumed": True}
    trained = runner.fit(cfg, run_dir, train_label_source=labels, init_from=init_from, progress=progress)
    ckpt = trained.last_checkpoint
    module = runner.load_module(ckpt) if ckpt is not None else trained.module
    lines, pred = scored_as_written(runner.predict(module, cfg, val.ids))
    res = evaluate_frames(val.ground_truth, pred, val.classes, val.ious)
    result = {"seed": cfg.seed, "val": res.to_json(), "checkpoint": str(ckpt) if ckpt else None,
              "seconds": round(trained.seconds, 1), "predictions": lines}
    return {**save_result(run_dir, key, result), "resumed": False}


def scored_as_written(pred: dict) -> tuple[dict, dict]:
    """({frame id: [KITTI label line]}, {frame id: objects read back from those lines}) of
    predictions: what ``plot-train predict`` writes and what the official protocol scores. Every
    figure of a run (AP, depth errors, the error analysis, a resumed run's numbers) comes from the
    read-back objects, so they agree with ``plot-train evaluate`` on the written files; a box at
    the IoU threshold can move AP_3D by a point or two between 1 cm and full precision
    (docs/RESULTS.md, round 3)."""
    from plot_train.data.kitti.labels import format_label_line

    lines = {fid: [format_label_line(o) for o in objs] for fid, objs in pred.items()}
    return lines, predictions_of({"predictions": lines})


def predictions_of(result: dict) -> dict:
    """The validation predictions of a :func:`train_scored` result as frame id -> KITTI objects."""
    from plot_train.data.kitti.labels import parse_label_line

    return {fid: [parse_label_line(ln, f"result.json predictions[{fid}]", i + 1) for i, ln in enumerate(lines)]
            for fid, lines in result["predictions"].items()}
