"""The ablation bench's validation set (issue 15): dense and replayed worlds in configs/ablation.yaml,
their cache keys, and a replayed KITTI tracking sequence loaded as BenchSequences whose truth is
KITTI's own boxes in the camera frame of each frame."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from plot_train.ablation.config import REPO_ROOT, ReplaySpec, config_from_dict, load_config

TRACKING = REPO_ROOT.parent / "shared" / "data" / "kitti_tracking" / "training"
need_tracking = pytest.mark.skipif(not (TRACKING / "label_02" / "0001.txt").is_file(),
                                   reason=f"no KITTI tracking labels in {TRACKING}")


def _fake_tracking(root: Path, names=("0001",)) -> Path:
    for kind in ("label_02", "oxts", "calib"):
        (root / kind).mkdir(parents=True, exist_ok=True)
        for n in names:
            (root / kind / f"{n}.txt").write_text(f"{kind} {n}\n")
    return root


def test_shipped_configs_parse_to_dense_plus_replay_and_classic():
    new = load_config(REPO_ROOT / "configs" / "ablation.yaml")
    assert new.world.scene == "dense" and new.preset == "default"
    assert len(new.world.replay.sequences) >= 3 and all(len(n) == 4 for n in new.world.replay.sequences)
    assert "dense worlds" in new.world.describe() and "replayed" in new.world.describe()
    quick = load_config(REPO_ROOT / "configs" / "ablation.yaml", quick=True)
    assert quick.world.frames < new.world.frames and len(quick.world.replay.sequences) == 1
    assert quick.world.replay.frames < new.world.replay.frames
    old = load_config(REPO_ROOT / "configs" / "ablation_classic.yaml")
    assert old.world.scene == "classic" and old.preset == "classic" and not old.world.replay.sequences
    assert old.world.seeds == (101, 202, 303, 404) and old.world.n_objects == 14


def test_world_kinds_parse(tmp_path):
    root = _fake_tracking(tmp_path / "tracking", ("0004", "0011"))
    cfg = config_from_dict({"world": {"scene": "dense", "seeds": [1], "density": 1.5,
                                      "replay": {"tracking_dir": str(root), "sequences": ["0004", "11"],
                                                 "frames": 7, "seed": 3}}})
    assert cfg.world.scene == "dense" and cfg.world.density == 1.5
    assert cfg.world.replay == ReplaySpec(str(root), ("0004", "0011"), 7, 3)
    # replays alone are a validation set; relative paths are the repository's
    only = config_from_dict({"world": {"seeds": [], "replay": {"tracking_dir": str(root), "sequences": ["0004"]}}})
    assert only.world.seeds == () and only.world.replay.path() == root
    assert ReplaySpec("x/y").path() == REPO_ROOT / "x" / "y"


@pytest.mark.parametrize("world, field", [
    ({"scene": "urban"}, "world.scene"),
    ({"density": 0}, "world.density"),
    ({"replay": {"sequences": [1]}}, "world.replay.sequences"),  # YAML's 0001 is the int 1
    ({"replay": {"sequences": "0001"}}, "world.replay.sequences"),
    ({"replay": {"sequence": ["0001"]}}, "world.replay: unknown key"),
    ({"replay": {"sequences": ["0001"], "tracking_dir": "/no/such/dir"}}, "world.replay.tracking_dir"),
    ({"replay": {"sequences": ["0001", "0001"], "tracking_dir": "TRACK"}}, "names a sequence twice"),
    ({"replay": {"sequences": ["0002"], "tracking_dir": "TRACK"}}, r"world.replay.sequences: '0002' has no"),
    ({"replay": {"sequences": ["0001"], "tracking_dir": "TRACK", "frames": 0}}, "world.replay.frames"),
    ({"seeds": [], "replay": {"sequences": []}}, "both empty"),
])
def test_bad_world_entries_name_the_file_and_field(tmp_path, world, field):
    import yaml

    root = _fake_tracking(tmp_path / "tracking")
    if "replay" in world and world["replay"].get("tracking_dir") == "TRACK":
        world = {**world, "replay": {**world["replay"], "tracking_dir": str(root)}}
    path = tmp_path / "ablation.yaml"
    path.write_text(yaml.safe_dump({"world": world}))
    with pytest.raises(ValueError) as err:
        load_config(path)
    assert str(path) in str(err.value) and field.replace("\\", "") in str(err.value).replace("\\", "")


def test_yaml_octal_sequence_name_is_refused(tmp_path):
    path = tmp_path / "ablation.yaml"
    path.write_text("world:\n  replay: {sequences: [0011]}\n")  # YAML 1.1: 0011 -> 9
    with pytest.raises(ValueError, match="quoted KITTI tracking sequence"):
        load_config(path)


def _stub_writer(monkeypatch, calls):
    """write_world that records its call and writes a world.json only (no rendering)."""
    from plot_train.data.synthetic import writer

    def fake(out, **kw):
        calls.append((Path(out), kw))
        (Path(out) / "world.json").write_text(json.dumps({"complete": True}))

    monkeypatch.setattr(writer, "write_world", fake)


def test_cache_folders_differ_by_scene_and_replay_source(tmp_path, monkeypatch):
    from plot_train.ablation.bench_set import ensure_replay_world, ensure_world

    calls: list = []
    _stub_writer(monkeypatch, calls)
    size = dict(frames=5, width=100, height=40)
    classic = ensure_world(tmp_path / "c", 1, 1, n_objects=3, **size)
    dense = ensure_world(tmp_path / "c", 1, 1, n_objects=3, scene="dense", **size)
    assert classic != dense and calls[1][1]["config"].scene == "dense" and calls[0][1]["config"].scene == "classic"
    assert ensure_world(tmp_path / "c", 1, 1, n_objects=3, scene="dense", **size) == dense and len(calls) == 2
    src = _fake_tracking(tmp_path / "t", ("0001", "0002"))
    r1 = ensure_replay_world(tmp_path / "c", src, "0001", seed=0, **size)
    r2 = ensure_replay_world(tmp_path / "c", src, "0002", seed=0, **size)
    assert len({classic, dense, r1, r2}) == 4 and calls[2][1]["replay"] == (src, ["0001"])
    assert calls[2][1]["replay_frames"] == 5 and calls[2][1]["config"].scene == "dense"
    # the same replay from a copy of the data elsewhere is the same world; edited labels are not
    copy = tmp_path / "copy"
    shutil.copytree(src, copy)
    assert ensure_replay_world(tmp_path / "c", copy, "0001", seed=0, **size) == r1 and len(calls) == 4
    (copy / "label_02" / "0001.txt").write_text("edited\n")
    assert ensure_replay_world(tmp_path / "c", copy, "0001", seed=0, **size) != r1
    assert ensure_replay_world(tmp_path / "c", src, "0001", seed=0, frames=6, width=100, height=40) != r1
    # nothing half-written is left beside the worlds
    assert not [p for p in (tmp_path / "c").iterdir() if p.name.startswith(".tmp")]


def test_interrupted_world_is_not_trusted(tmp_path, monkeypatch):
    from plot_train.ablation.bench_set import ensure_world
    from plot_train.data.synthetic import writer

    def broken(out, **kw):
        (Path(out) / "world.json").write_text("{}")
        raise KeyboardInterrupt

    monkeypatch.setattr(writer, "write_world", broken)
    with pytest.raises(KeyboardInterrupt):
        ensure_world(tmp_path, 1, 1, frames=5, width=100, height=40, n_objects=3, scene="dense")
    assert not [p for p in tmp_path.iterdir() if not p.name.startswith(".tmp")]
    calls: list = []
    _stub_writer(monkeypatch, calls)
    ensure_world(tmp_path, 1, 1, frames=5, width=100, height=40, n_objects=3, scene="dense")
    assert len(calls) == 1  # written again, not taken from the interrupted folder


@need_tracking
def test_replayed_world_loads_as_bench_sequences_with_kitti_truth(tmp_path):
    """Frames 0-3 of KITTI tracking 0001 replayed at 310x94: every labeled object of the bench's
    truth is a real KITTI box (same track, class, size, x, z, heading in the camera of its frame)."""
    from plot_train.ablation.bench_set import ground_truth, load_replays, load_validation_set
    from plot_train.ablation.config import WorldSpec
    from plot_train.data.kitti.tracking import read_tracking_labels
    from plot_train.data.synthetic.config import WorldConfig

    spec = WorldSpec(seeds=(), width=310, height=94, replay=ReplaySpec(str(TRACKING), ("0001",), 4, 700))
    seqs = load_validation_set(tmp_path, spec)
    assert [(s.tag, s.name, len(s.frames)) for s in seqs] == [("kitti", "0001", 4)]
    s = seqs[0]
    assert s.frame_name(3) == "kitti/0001/000003" and s.world_seed == 701
    np.testing.assert_allclose(s.frames[0].K, WorldConfig(width=310, height=94).K)
    assert s.frames[0].image.shape[:2] == (94, 310)
    real = read_tracking_labels(TRACKING / "label_02" / "0001.txt")
    n = 0
    for t in range(4):
        real_t = {tid: o for tid, o in real.get(t, []) if tid >= 0 and o.type != "DontCare"}
        for tid, o in s.truth.labels.get(t, []):
            if o.type == "DontCare":
                continue
            r = real_t[int(tid)]
            assert o.type == r.type
            np.testing.assert_allclose(np.asarray(o.location)[[0, 2]], r.location[[0, 2]], atol=1e-3)
            np.testing.assert_allclose(o.dims, r.dims, atol=1e-3)
            assert abs(np.angle(np.exp(1j * (o.ry - r.ry)))) < 1e-3
            n += 1
    assert n >= 20  # 0001 starts with ~8 cars a frame
    gt, moving, names = ground_truth(seqs)
    assert names == [s.frame_name(t) for t in range(4)] and len(gt) == len(moving)
    assert (gt.type == "Car").sum() >= 16
    # written once: a second load reads the cache
    again = load_replays(tmp_path, spec.replay, width=310, height=94)
    assert again[0].root == s.root and len(list(tmp_path.iterdir())) == 1
