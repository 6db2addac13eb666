"""``plot-train label`` backends by name, given 2D boxes, --segmenter none, sectioned configs, video
errors, report.md and the commands of docs/label_your_own_video.md, on a tiny synthetic world."""

import argparse
import re
import shlex
from pathlib import Path

import numpy as np
import pytest

from plot_train.data.kitti.labels import read_label_file, write_label_file
from plot_train.data.kitti.poses import read_poses
from plot_train.data.kitti.sidecar import read_sidecar
from plot_train.data.kitti.tracking import read_tracking_labels

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world

    out = tmp_path_factory.mktemp("world") / "w"
    cfg = WorldConfig(width=416, height=128, frames=12, n_objects=6, threads=1)
    write_world(out, sequences=1, seed=5, config=cfg, log=lambda *a, **k: None)
    return out


@pytest.fixture(scope="module")
def gt(world):
    """{frame: [(track id, KittiObject)]} of the world's sequence 0000 (KITTI tracking format)."""
    return read_tracking_labels(world / "sequences" / "0000" / "label_02.txt")


@pytest.fixture(scope="module")
def kitti_boxes(world, gt, tmp_path_factory):
    """The world's GT 2D boxes as per-frame KITTI label files in a sub-folder named like the sequence."""
    d = tmp_path_factory.mktemp("boxes")
    for t in range(12):
        write_label_file(d / "0000" / f"{t:06d}.txt", [o for _, o in gt.get(t, [])])
    return d


@pytest.fixture(scope="module")
def mot_file(gt, tmp_path_factory):
    """The world's Car GT boxes as a MOT det.txt (1-based frames, left top width height score)."""
    p = tmp_path_factory.mktemp("mot") / "det.txt"
    lines = []
    for t, objs in sorted(gt.items()):
        for tid, o in objs:
            if o.type == "Car":
                left, tp, r, b = o.bbox
                lines.append(f"{t + 1},{tid},{left:.2f},{tp:.2f},{r - left:.2f},{b - tp:.2f},0.9,-1,-1,-1")
    p.write_text("\n".join(lines) + "\n")
    return p


def _parser():
    from plot_train.plot.command import add_arguments

    p = argparse.ArgumentParser(prog="plot-train label")
    add_arguments(p)
    return p


def _build(argv, section=None):
    """Parse ``argv`` and build the Perception the command would build (no window is labeled)."""
    from plot_train.perception.registry import build_perception
    from plot_train.plot.command_backends import find_world, resolve_perception

    args = _parser().parse_args(argv)
    synthetic = (Path(args.data) / "world.json").is_file()
    w = find_world(args)
    kw = resolve_perception(args, section, synthetic=synthetic, layout=args.layout, world=w)
    return kw, build_perception(**kw, world=w)


def _label(world, out, *extra):
    from plot_train.cli import main

    return main(["label", "--data", str(world), "--layout", "synthetic", "--out", str(out), "--frames", "6", *extra])


def _bev_hits(objs, truth_objs, iou=0.3):
    from plot_train.geometry.iou import iou_bev

    if not objs or not truth_objs:
        return 0
    g7 = np.array([[*o.location, *o.dims, o.ry] for o in truth_objs])
    p7 = np.array([[*o.location, *o.dims, o.ry] for o in objs])
    return int((iou_bev(g7, p7).max(1) >= iou).sum())


def test_flags_build_the_named_backends(world, kitti_boxes, mot_file):
    from plot_train.perception.boxes import BoxSegmenter, KittiBoxFolder, MotDetections
    from plot_train.perception.flow import FlowTracker
    from plot_train.perception.sim import SimDepth, SimSegmenter, SimTracker

    base = ["--data", str(world), "--layout", "synthetic", "--out", "x"]
    _, p = _build(base + ["--backend", "sim", "--preset", "clean"])
    assert (type(p.segmenter), type(p.depth), type(p.tracker)) == (SimSegmenter, SimDepth, SimTracker)
    assert p.segmenter.identity() != _build(base + ["--backend", "sim"])[1].segmenter.identity()  # preset reached
    _, p = _build(base + ["--backend", "flow"])
    assert (type(p.segmenter), type(p.depth), type(p.tracker)) == (SimSegmenter, SimDepth, FlowTracker)
    # a per-part flag overrides the shorthand; the rest keeps it
    _, p = _build(base + ["--backend", "sim", "--tracker", "flow", "--tracker-option", "preset=fast"])
    assert isinstance(p.tracker, FlowTracker) and isinstance(p.depth, SimDepth)
    kw, p = _build(base + ["--boxes", str(kitti_boxes), "--depth", "sim", "--tracker", "sim"])
    assert kw["segmenter"] == "boxes" and isinstance(p.segmenter, BoxSegmenter)
    assert isinstance(p.segmenter.boxes, KittiBoxFolder) and isinstance(p.segmenter.depth, SimDepth)
    kw, p = _build(base + ["--segmenter", "boxes", "--boxes", str(mot_file), "--boxes-format", "mot",
                           "--boxes-class", "Car", "--backend", "sim"])
    assert isinstance(p.segmenter.boxes, MotDetections) and kw["segmenter_options"]["cls"] == "Car"
    _, p = _build(base + ["--segmenter", "none", "--backend", "sim"])
    assert p.segmenter is None and isinstance(p.tracker, SimTracker)
    with pytest.raises(SystemExit, match="--boxes PATH"):
        _build(base + ["--segmenter", "boxes"])
    with pytest.raises(SystemExit, match="boxes-format mot"):
        _build(base + ["--boxes", str(mot_file), "--boxes-format", "kitti"])
    # sim backends need the world; real data without one refuses them by flag name
    real = ["--data", str(kitti_boxes), "--layout", "kitti-raw", "--out", "x"]
    with pytest.raises(SystemExit, match="--segmenter sim"):
        _build(real + ["--backend", "sim"])
    kw, _ = resolve_only(real + ["--backend", "flow"])
    assert (kw["segmenter"], kw["depth"], kw["tracker"]) == ("none", "lidar", "flow")


def resolve_only(argv, section=None):
    from plot_train.plot.command_backends import find_world, resolve_perception

    args = _parser().parse_args(argv)
    return resolve_perception(args, section, synthetic=False, layout=args.layout, world=find_world(args)), args


def test_config_sections_and_flags_override(world, tmp_path):
    from plot_train.perception.flow import FlowTracker
    from plot_train.perception.sim import SimTracker
    from plot_train.plot.command import load_label_config

    cfg_file = tmp_path / "label.yaml"
    cfg_file.write_text("plot:\n  window: 7\n  hungarian_iou: 0.35\nperception:\n  segmenter: sim\n  depth: sim\n"
                        "  tracker: flow\n  tracker_options: {preset: fast}\n")
    args = _parser().parse_args(["--data", str(world), "--layout", "synthetic", "--out", "x", "--config",
                                 str(cfg_file)])
    cfg, section = load_label_config(args)
    assert cfg.window == 7 and cfg.memory.hungarian_iou == 0.35 and section["tracker"] == "flow"
    kw, p = _build(["--data", str(world), "--layout", "synthetic", "--out", "x"], section)
    assert isinstance(p.tracker, FlowTracker) and kw["tracker_options"] == {"preset": "fast"}
    kw, p = _build(["--data", str(world), "--layout", "synthetic", "--out", "x", "--tracker", "sim"], section)
    assert isinstance(p.tracker, SimTracker) and "preset" in kw["tracker_options"]  # config's flow options dropped
    kw, _ = _build(["--data", str(world), "--layout", "synthetic", "--out", "x", "--backend", "sim"], section)
    assert kw["tracker"] == "sim"  # --backend is a flag too: it beats the config
    # the shipped configs load: plot keys into PlotConfig, perception into registry kwargs
    for name in ("kitti_plot.yaml", "kitti360_plot.yaml"):
        args = _parser().parse_args(["--data", "d", "--layout", "kitti360", "--out", "x", "--config",
                                     str(ROOT / "configs" / name), "--segmenter", "boxes", "--boxes", str(tmp_path)])
        cfg, section = load_label_config(args)
        assert cfg.window == 20 and section["depth"] == "unidepth"
        kw, _ = resolve_only(["--data", "d", "--layout", "kitti360", "--out", "x", "--segmenter", "boxes",
                              "--boxes", str(tmp_path)], section)
        assert (kw["segmenter"], kw["depth"], kw["tracker"]) == ("boxes", "unidepth", "alltracker")
        assert "box_threshold" not in kw["segmenter_options"] and kw["tracker_options"]["window_len"] == 16


def test_boxes_segmenter_labels_the_world_and_writes_report(world, gt, kitti_boxes, mot_file, tmp_path, capsys):
    out = tmp_path / "boxes"
    assert _label(world, out, "--boxes", str(kitti_boxes), "--depth", "sim", "--tracker", "sim",
                  "--preset", "clean") == 0
    files = sorted((out / "sequences" / "0000" / "label_2").glob("*.txt"))
    assert len(files) == 12
    hits = total = 0
    for f in files:
        t = int(f.stem)
        truth = [o for _, o in gt.get(t, []) if o.type == "Car" and o.bbox[3] - o.bbox[1] > 25 and o.occluded <= 1]
        total += len(truth)
        hits += _bev_hits([o for o in read_label_file(f) if o.type == "Car"], truth)
    assert total >= 3 and hits / total >= 0.6, (hits, total)
    side = read_sidecar(files[5])
    assert side["provenance"]["perception"]["segmenter"]["name"] == "boxes"
    # the sidecar records how each observed box's mask was made (issue 10: depth mode or eroded box)
    mask_flags = {fl for p in files for obj in read_sidecar(p)["flags"] for fl in obj if fl.startswith("mask:")}
    assert mask_flags and mask_flags <= {"mask:depth_mode", "mask:eroded_box"}, mask_flags
    report = (out / "report.md").read_text()
    assert "windows labeled | 2" in report and "## Timings" in report and "| segmenter | boxes |" in report
    capsys.readouterr()
    # MOT detections (Car only): one window, cars only
    out2 = tmp_path / "mot"
    assert _label(world, out2, "--boxes", str(mot_file), "--boxes-class", "Car", "--backend", "sim",
                  "--preset", "clean", "--limit", "1") == 0
    objs = [o for f in sorted((out2 / "sequences" / "0000" / "label_2").glob("*.txt")) for o in read_label_file(f)]
    assert objs and {o.type for o in objs} == {"Car"}


def test_segmenter_none_writes_poses_and_tracks_no_boxes(world, tmp_path, capsys):
    out = tmp_path / "none"
    assert _label(world, out, "--segmenter", "none", "--backend", "sim", "--preset", "clean") == 0
    seq = out / "sequences" / "0000"
    files = sorted((seq / "label_2").glob("*.txt"))
    assert len(files) == 12 and all(read_label_file(f) == [] for f in files)  # written empty
    est = read_poses(seq / "poses.txt")
    truth = read_poses(world / "sequences" / "0000" / "poses.txt")
    assert est.shape == (12, 4, 4)
    assert np.linalg.norm(est[:, :3, 3] - truth[:, :3, 3], axis=1).max() < 0.3
    tr = np.load(out / "tracks" / "0000_000000.npz")
    assert tr["tracks"].shape[0] == 6 and tr["tracks"].shape[1] > 50 and tr["visibility"].any()
    assert list(tr["frame_ids"]) == list(range(6))
    assert "--segmenter none" in (out / "report.md").read_text()


def test_kitti_object_layout_via_devkit_mapping(world, kitti_boxes, tmp_path):
    """The real-KITTI object path (KittiObjectAdjacent: devkit mapping + raw tree) on the world's object layout."""
    from plot_train.cli import main

    out = tmp_path / "obj"
    # --mapping is derived (DATA/devkit/mapping); --raw given
    assert main(["label", "--data", str(world / "object"), "--layout", "kitti-object", "--raw",
                 str(world / "sequences"), "--boxes", str(kitti_boxes), "--depth", "sim", "--tracker", "sim",
                 "--preset", "clean", "--frames", "5", "--out", str(out)]) == 0
    label = out / "training" / "label_2" / "000000.txt"
    assert label.is_file() and read_sidecar(label)["frame_in_window"] == 2
    assert (out / "report.md").is_file()
    with pytest.raises(SystemExit, match="--raw DIR"):
        main(["label", "--data", str(world / "object"), "--layout", "kitti-object", "--backend", "flow",
              "--out", str(out)])


def test_video_needs_a_monocular_depth_backend(tmp_path):
    import cv2

    from plot_train.cli import main

    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(3):
        cv2.imwrite(str(frames / f"f{i}.png"), np.full((32, 48, 3), 40 * i, np.uint8))
    for extra in ([], ["--backend", "flow"], ["--depth", "lidar"]):
        with pytest.raises(SystemExit, match=re.escape("video needs --depth hf-depth|unidepth|moge")):
            main(["label", "--layout", "video", "--data", str(frames), "--out", str(tmp_path / "o"), *extra])
    from plot_train.plot.command_layouts import open_real_sequences

    args = _parser().parse_args(["--layout", "video", "--data", str(frames), "--out", "o", "--intrinsics",
                                 "50", "51", "24", "16"])
    (seq,) = open_real_sequences(args)
    assert seq.records[0].K[0, 0] == 50 and seq.records[0].K[1, 2] == 16


def _doc_commands() -> list[list[str]]:
    text = (ROOT / "docs" / "label_your_own_video.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)```", text, flags=re.S)
    cmds = []
    for b in blocks:
        joined = re.sub(r"\\\n\s*", " ", b)
        cmds += [shlex.split(line)[2:] for line in joined.splitlines() if line.strip().startswith("plot-train label")]
    return cmds


def test_every_label_command_of_the_doc_parses():
    from plot_train.perception.arguments import parse_options
    from plot_train.plot.command import load_label_config
    from plot_train.plot.command_backends import resolve_perception

    cmds = _doc_commands()
    assert len(cmds) >= 5
    p = _parser()
    for argv in cmds:
        args = p.parse_args(argv)  # SystemExit (argparse error) on an unknown flag
        for part in ("segmenter", "depth", "tracker"):
            parse_options(getattr(args, f"{part}_option"))
        section = None
        if args.config:
            assert (ROOT / args.config).is_file(), args.config
            args.config = str(ROOT / args.config)
            section = load_label_config(args)[1]
        if not args.boxes:  # the doc's box paths are placeholders; the rest must resolve to backends
            kw = resolve_perception(args, section, synthetic=False, layout=args.layout, world=None)
            assert kw["segmenter"] in ("grounded-sam", "none") and kw["depth"] != "sim"


CLIP = ROOT.parent / "shared" / "data" / "kitti_raw_clip" / "2011_09_26" / "clip_sync" / "image_02" / "data"


@pytest.fixture(scope="module")
def video_frames(tmp_path_factory):
    """8 real KITTI frames at 414 x 125 (a third of 1242 x 375) as a plain frame folder."""
    import cv2

    if not CLIP.is_dir():
        pytest.skip(f"real KITTI clip not found at {CLIP}")
    d = tmp_path_factory.mktemp("video")
    for i, p in enumerate(sorted(CLIP.glob("*.png"))[:8]):
        img = cv2.imread(str(p))
        cv2.imwrite(str(d / f"frame{i}.png"), cv2.resize(img, (414, 125), interpolation=cv2.INTER_AREA))
    return d


def test_video_with_a_tiny_depth_model_end_to_end(video_frames, tmp_path):
    """--layout video through the real hf-depth loading path (a tiny random Depth Anything saved
    here), segmenter none, flow tracker: poses for every frame, the default-K guess stated."""
    pytest.importorskip("transformers")
    from plot_train.cli import main
    from tests.perception.test_real_adapters import build_tiny_depth_anything

    w = tmp_path / "weights"
    build_tiny_depth_anything(w / "depth")
    out = tmp_path / "out"
    assert main(["label", "--layout", "video", "--data", str(video_frames), "--segmenter", "none", "--depth",
                 "hf-depth", "--tracker", "flow", "--weights", str(w), "--device", "cpu", "--frames", "8",
                 "--out", str(out)]) == 0
    name = video_frames.name
    assert read_poses(out / "poses" / f"{name}.txt").shape == (8, 4, 4)
    assert len(list((out / name / "label_2").glob("*.txt"))) == 8
    report = (out / "report.md").read_text()
    assert "loader default guess" in report and "fx 496.8" in report  # 1.2 * 414


def test_video_intrinsics_estimated_by_the_depth_model(video_frames, tmp_path, monkeypatch):
    """A depth backend that estimates K (moge, through a stand-in module with a known answer) sets
    one K on every frame; --intrinsics beats it."""
    import sys
    import types

    import torch

    from plot_train.cli import main

    class FakeMoGe(torch.nn.Module):
        @classmethod
        def from_pretrained(cls, path):
            return cls()

        def infer(self, image, fov_x=None, resolution_level=9, num_tokens=None, apply_mask=True,
                  force_projection=True, use_fp16=True):
            H, W = image.shape[-2:]
            yy = torch.arange(H, dtype=torch.float32)[:, None].expand(H, W)
            depth = 4.0 + 30.0 * yy / H  # a plane-like ramp, metres
            Kn = torch.tensor([[0.6, 0, 0.5], [0, 1.9, 0.45], [0, 0, 1]])  # fx/W, fy/H, cx/W, cy/H
            return {"depth": depth, "mask": torch.ones(H, W, dtype=torch.bool), "intrinsics": Kn, "points": None}

    v2 = types.ModuleType("moge.model.v2")
    v2.MoGeModel = FakeMoGe
    for name in ("moge", "moge.model"):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    monkeypatch.setitem(sys.modules, "moge.model.v2", v2)
    (tmp_path / "w" / "moge").mkdir(parents=True)
    (tmp_path / "w" / "moge" / "model.pt").write_bytes(b"x")
    base = ["label", "--layout", "video", "--data", str(video_frames), "--segmenter", "none", "--depth", "moge",
            "--tracker", "flow", "--weights", str(tmp_path / "w"), "--device", "cpu", "--frames", "8"]
    assert main(base + ["--out", str(tmp_path / "est")]) == 0
    report = (tmp_path / "est" / "report.md").read_text()
    assert "estimated by --depth moge" in report and "fx 248.4 fy 237.5 cx 207.0 cy 56.2" in report
    assert main(base + ["--intrinsics", "300", "300", "207", "62", "--out", str(tmp_path / "given")]) == 0
    report = (tmp_path / "given" / "report.md").read_text()
    assert "fx 300.0 fy 300.0 cx 207.0 cy 62.0, given" in report
