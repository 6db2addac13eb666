"""Write synthetic worlds to disk: the raw / tracking layout per sequence and the KITTI object layout.

On-disk layout (everything written atomically; the same seed gives byte-identical files)::

    DIR/world.json                       seed, config, sequence names and their seeds
    DIR/sequences/NNNN/
        image_02/000000.png ...          RGB 8-bit
        depth/000000.npy ...             float16 metres, z along the camera axis, 0 = sky
        instance/000000.png ...          uint16 PNG, 0 = background, track_id + 1 = object
        calib.txt                        KITTI object-style calib (P0..P3, R0_rect, Tr_velo_to_cam, Tr_imu_to_velo)
        poses.txt                        KITTI odometry rows, cam_t -> cam_0
        label_02.txt                     KITTI tracking labels with track ids (DontCare: id -1)
        motion.json                      per track: class, kind, moving flag, per-frame speed (m/s)
        gt.npz                           exact per-frame truth of every agent (see ``write_sequence``)
        world.json                       this sequence's seed and config
    DIR/object/training/{image_2,calib,label_2}/NNNNNN.{png,txt}   keyframes (KITTI object layout)
    DIR/object/ImageSets/{train,val,trainval}.txt                  split by sequence
    DIR/object/devkit/mapping/train_mapping.txt                    'synthetic NNNN FFFFFFFFFF' per line
    DIR/object/devkit/mapping/train_rand.txt                       1-based permutation, one line

Convention: the rendered camera is KITTI's camera 2 and the reference rectified camera at
once (P2 = P0 = [K | 0], R0_rect = I), so labels, depth and poses are all in the frame of
the camera whose images are written. P1 / P3 carry KITTI's 0.54 m stereo baseline.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plot_train.data.atomic import (
    atomic_save_npy,
    atomic_save_npz,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
)
from plot_train.data.synthetic.annotate import WRITTEN_LABEL, annotate_frame, truth_to_objects
from plot_train.data.synthetic.config import WorldConfig
from plot_train.data.synthetic.render import Renderer
from plot_train.data.synthetic.world import World, generate_world

STEREO_BASELINE = 0.54  # metres (KITTI)
MAPPING_DATE = "synthetic"


def sequence_name(i: int) -> str:
    return f"{i:04d}"


def sequence_seed(seed: int, i: int) -> int:
    """The world seed of sequence ``i`` of a run with ``seed`` (independent streams)."""
    return int(np.random.SeedSequence([int(seed), int(i), 0x5E9]).generate_state(1)[0])


def make_calib(K: np.ndarray):
    """The KittiCalib of a synthetic sequence (see the module Convention)."""
    from plot_train.data.kitti.calib import KittiCalib

    P0 = np.hstack([K, np.zeros((3, 1))])
    P1 = P0.copy()
    P1[0, 3] = -K[0, 0] * STEREO_BASELINE
    velo = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, -0.08], [1.0, 0.0, 0.0, -0.27]])
    imu = np.array([[1.0, 0.0, 0.0, -0.81], [0.0, 1.0, 0.0, 0.32], [0.0, 0.0, 1.0, -0.8]])
    return KittiCalib(P0=P0, P1=P1, P2=P0.copy(), P3=P1.copy(), R0_rect=np.eye(3), Tr_velo_to_cam=velo,
                      Tr_imu_to_velo=imu)


def _png(image: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


@dataclass
class SequenceSummary:
    name: str
    frames: int
    objects: int
    labels: int  # written non-DontCare labels over all frames
    seconds_render: float


def write_sequence(seq_dir: Path, world: World, threads: int | None = None, log=None) -> SequenceSummary:
    """Render every frame of ``world`` and write the sequence folder (layout in the module docstring).

    ``gt.npz`` holds, with N agents and T frames: ``track_ids`` (N,), ``classes`` (N,) str,
    ``kinds`` (N,) str, ``dims`` (N, 3) h w l, ``box7`` (T, N, 7) camera-t frame for every agent
    (also when not visible), ``bbox`` (T, N, 4) visible-mask ltrb, ``visible_px`` / ``amodal_px``
    (T, N), ``truncation`` (T, N), ``occlusion`` (T, N), ``written`` (T, N) 0 none / 1 label /
    2 DontCare, ``world_pose`` (T, N, 3) (x, z, ry) in the world frame, ``cam_to_world`` (T, 4, 4),
    ``K`` (3, 3).
    """
    import time

    from plot_train.data.kitti.calib import write_calib_file
    from plot_train.data.kitti.poses import write_poses
    from plot_train.data.kitti.tracking import write_tracking_labels

    seq_dir = Path(seq_dir)
    cfg = world.config
    renderer = Renderer(world, threads=threads)
    T, N = world.frames, len(world.agents)
    keys = ["box7", "bbox", "visible_px", "amodal_px", "truncation", "occlusion", "written"]
    gt = {k: [] for k in keys}
    labels: dict[int, list] = {}
    t_render = 0.0
    n_labels = 0
    for t in range(T):
        t0 = time.perf_counter()
        r = renderer.render(t)
        t_render += time.perf_counter() - t0
        truth = annotate_frame(world, renderer, t, r)
        for k in keys:
            gt[k].append(getattr(truth, k))
        labels[t] = truth_to_objects(world, truth)
        n_labels += int((truth.written == WRITTEN_LABEL).sum())
        name = f"{t:06d}"
        atomic_write_bytes(seq_dir / "image_02" / f"{name}.png", _png(r.rgb[:, :, ::-1]))
        atomic_save_npy(seq_dir / "depth" / f"{name}.npy", r.depth.astype(np.float16))
        atomic_write_bytes(seq_dir / "instance" / f"{name}.png", _png(r.instance))
        if log is not None and (t + 1) % 20 == 0:
            log(f"  {seq_dir.name}: {t + 1}/{T} frames")
    write_calib_file(seq_dir / "calib.txt", make_calib(cfg.K))
    write_poses(seq_dir / "poses.txt", world.cam_to_cam0())
    write_tracking_labels(seq_dir / "label_02.txt", labels)
    motion = {
        "fps": cfg.fps,
        "ego_speed": [round(float(v), 4) for v in world.ego_speed],
        "tracks": {
            str(a.track_id): {
                "class": a.cls, "kind": a.kind, "moving": a.moving,
                "speed": [round(float(v * cfg.fps), 4) for v in a.speed],
            }
            for a in world.agents
        },
    }
    atomic_write_json(seq_dir / "motion.json", motion)
    arrays = {k: np.stack(v) if T else np.zeros((0, N)) for k, v in gt.items()}
    atomic_save_npz(
        seq_dir / "gt.npz",
        track_ids=np.array([a.track_id for a in world.agents], np.int64),
        classes=np.array([a.cls for a in world.agents], dtype="U16"),
        kinds=np.array([a.kind for a in world.agents], dtype="U16"),
        dims=np.array([a.dims for a in world.agents], np.float64).reshape(N, 3),
        world_pose=np.stack([np.stack([a.x, a.z, a.ry], -1) for a in world.agents], 1) if N else np.zeros((T, 0, 3)),
        cam_to_world=world.cam_to_world,
        K=cfg.K,
        **arrays,
    )
    atomic_write_json(seq_dir / "world.json", {"seed": world.seed, "config": cfg.to_dict()})
    return SequenceSummary(seq_dir.name, T, N, n_labels, t_render)


def keyframes(frames: int, stride: int, margin: int) -> list[int]:
    """Keyframe indices with ``margin`` neighbours on both sides, every ``stride`` frames.

    A sequence too short for any (frames < 2 * margin + 1) gives its middle frame.
    """
    if frames <= 0:
        return []
    if frames < 2 * margin + 1:
        return [frames // 2]
    return list(range(margin, frames - margin, max(1, stride)))


def write_object_layout(out: Path, seq_names: list[str], cfg: WorldConfig, seed: int) -> dict:
    """KITTI object layout of the sequences' keyframes under ``out / 'object'`` (module docstring).

    The devkit mapping lists keyframes in (sequence, frame) order; object frame i is mapping line
    train_rand[i] - 1, where train_rand is a seeded 1-based permutation (as in the KITTI devkit).
    ImageSets: val holds whole sequences (a seeded choice of round(val_fraction * N), at least
    one when N >= 2), train the others, trainval all.
    """
    from plot_train.data.kitti.calib import write_calib_file
    from plot_train.data.kitti.labels import write_label_file
    from plot_train.data.kitti.poses import read_poses
    from plot_train.data.kitti.tracking import read_tracking_labels

    out = Path(out)
    obj = out / "object"
    entries = []  # (sequence, frame)
    for name in seq_names:
        n = len(read_poses(out / "sequences" / name / "poses.txt"))  # one pose per written frame
        for t in keyframes(n, cfg.keyframe_stride, cfg.keyframe_margin):
            entries.append((name, t))
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x0B7]))
    rand = rng.permutation(len(entries)) + 1  # object frame i <- mapping line rand[i] - 1
    n_val = 0 if len(seq_names) < 2 else max(1, int(round(cfg.val_fraction * len(seq_names))))
    val_seqs = set(np.array(seq_names)[rng.permutation(len(seq_names))[:n_val]].tolist()) if n_val else set()
    calib = make_calib(cfg.K)
    tracking_cache: dict[str, dict] = {}
    train, val = [], []
    for i, line in enumerate(rand):
        name, t = entries[line - 1]
        src = out / "sequences" / name
        stem = f"{i:06d}"
        atomic_write_bytes(obj / "training" / "image_2" / f"{stem}.png", (src / "image_02" / f"{t:06d}.png").read_bytes())
        write_calib_file(obj / "training" / "calib" / f"{stem}.txt", calib)
        if name not in tracking_cache:
            tracking_cache[name] = read_tracking_labels(src / "label_02.txt")
        write_label_file(obj / "training" / "label_2" / f"{stem}.txt", [o for _, o in tracking_cache[name].get(t, [])])
        (val if name in val_seqs else train).append(stem)
    sets = obj / "ImageSets"
    atomic_write_text(sets / "train.txt", "".join(s + "\n" for s in sorted(train)))
    atomic_write_text(sets / "val.txt", "".join(s + "\n" for s in sorted(val)))
    atomic_write_text(sets / "trainval.txt", "".join(s + "\n" for s in sorted(train + val)))
    mapping = obj / "devkit" / "mapping"
    atomic_write_text(mapping / "train_mapping.txt", "".join(f"{MAPPING_DATE} {n} {t:010d}\n" for n, t in entries))
    atomic_write_text(mapping / "train_rand.txt", ",".join(str(int(r)) for r in rand) + "\n")
    return {"keyframes": len(entries), "train": len(train), "val": len(val), "val_sequences": sorted(val_seqs)}


LAYOUT_TAG = "plot-train synthetic v1"


def _prepare_out(out: Path) -> None:
    """Make ``out`` ready: new or empty, or a previous synthetic world whose sequences/ and object/
    are removed first (so no stale frame of a longer earlier run survives). Anything else is refused."""
    import json
    import shutil

    if not out.exists() or not any(out.iterdir()):
        return
    marker = out / "world.json"
    try:
        tag = json.loads(marker.read_text()).get("layout")
    except (OSError, ValueError, AttributeError):
        tag = None
    if tag != LAYOUT_TAG:
        raise FileExistsError(f"{out} is not empty and holds no synthetic world ({marker} missing or foreign); "
                              "choose an empty or new folder")
    for sub in ("sequences", "object"):
        if (out / sub).exists():
            shutil.rmtree(out / sub)


def world_is_complete(out: str | Path) -> bool:
    """True when ``out`` holds a synthetic world whose writing finished (``world.json`` says
    ``"complete": true``); False for a missing, foreign, unreadable or interrupted one."""
    import json

    try:
        return json.loads((Path(out) / "world.json").read_text()).get("complete") is True
    except (OSError, ValueError, AttributeError):
        return False


def write_world(out: str | Path, *, sequences: int, seed: int, config: WorldConfig, log=print,
                replay: tuple[str | Path, list[str]] | None = None, replay_frames: int | None = None) -> dict:
    """Generate, render and write ``sequences`` sequences and the object layout under ``out``.

    With ``replay = (tracking_dir, [NNNN, ...])`` the sequences instead replay those KITTI
    tracking sequences (:mod:`plot_train.data.synthetic.replay`), named as in KITTI, each
    ``replay_frames`` long (None: all its frames); ``sequences`` is then ignored.
    """
    import time

    out = Path(out)
    _prepare_out(out)
    if replay is None:
        names = [sequence_name(i) for i in range(sequences)]
        seeds = [sequence_seed(seed, i) for i in range(sequences)]
    else:
        names = [str(n) for n in replay[1]]
        seeds = [sequence_seed(seed, i) for i in range(len(names))]
    header = {
        "seed": int(seed), "config": config.to_dict(),
        "sequences": {n: s for n, s in zip(names, seeds)},
        "replay": None if replay is None else {"tracking_dir": str(replay[0]), "sequences": names},
        "layout": LAYOUT_TAG,
    }
    # world.json marks the folder as ours at once (so a rerun may clear it); "complete" only at the end,
    # so an interrupted run is never mistaken for a finished world (world_is_complete)
    atomic_write_json(out / "world.json", {**header, "complete": False})
    summaries = []
    t0 = time.perf_counter()
    for name, s in zip(names, seeds):
        if replay is None:
            world = generate_world(s, config)
        else:
            from plot_train.data.synthetic.replay import replay_world

            world = replay_world(replay[0], name, config, seed=s, frames=replay_frames)
        summ = write_sequence(out / "sequences" / name, world, log=log)
        summaries.append(summ)
        if log:
            log(f"sequence {name}: {summ.frames} frames, {summ.objects} objects, {summ.labels} labels, "
                f"render {summ.seconds_render / max(summ.frames, 1) * 1000:.0f} ms/frame")
    obj = write_object_layout(out, names, config, seed)
    atomic_write_json(out / "world.json", {**header, "complete": True})
    if log:
        log(f"object layout: {obj['keyframes']} keyframes ({obj['train']} train / {obj['val']} val); "
            f"total {time.perf_counter() - t0:.1f} s -> {out}")
    return {"sequences": [s.__dict__ for s in summaries], "object": obj}

