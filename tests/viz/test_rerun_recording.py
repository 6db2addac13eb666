"""``plot-train label --rerun`` and ``plot-train view`` on a tiny synthetic world, read back with rerun's reader.

World: 1 sequence of 12 frames at 416 x 128, 6 objects (as tests/plot/test_plot_command.py), labeled
with the clean sim backends in 6-frame windows (2 windows) and in the kitti-object layout.
Expected values come from the files the run wrote: each label file's boxes, centre = location -
(0, h/2, 0) in camera t, moved by the window marker's cam_to_ref[t]; ground truth from the world's
label_02.txt, moved the same way.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("rerun")

from plot_train.data.kitti.labels import read_label_file  # noqa: E402
from plot_train.data.kitti.sidecar import read_sidecar  # noqa: E402
from plot_train.data.kitti.tracking import read_tracking_labels  # noqa: E402
from plot_train.plot import rerun_recording as R  # noqa: E402
from tests.viz.rrd import read_recording  # noqa: E402

BOXES = "/" + R.LABELS_3D
LIVE_ENTITIES = {"/" + p for p in (R.WORLD, R.CAMERA, R.IMAGE, R.MASKS, R.DETECTIONS, R.LABELS_2D, R.TRACKS_BACKGROUND,
                                   R.TRACKS_OBJECT, R.DEPTH, R.TRAJECTORY, R.LABELS_3D, R.TRUTH_3D, R.CLOUDS, R.INFO)}


def _main(*argv):
    from plot_train.cli import main

    return main([str(a) for a in argv])


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    out = tmp_path_factory.mktemp("world")
    assert _main("synth", "--out", out, "--sequences", "1", "--frames", "12", "--seed", "5", "--resolution", "416",
                 "128", "--objects", "6", "--threads", "1", "--scene", "classic") == 0
    return out


@pytest.fixture(scope="module")
def sequence_run(world, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "labels"
    assert _main("label", "--data", world, "--layout", "synthetic", "--backend", "sim", "--preset", "clean",
                 "--out", out, "--frames", "6", "--pictures", "--rerun", out / "live.rrd") == 0
    assert _main("view", out, "--out", out / "view.rrd") == 0
    return out


def _centres_by_hand(objs, cam_to_ref):
    """Box centres in the reference frame: bottom centre minus half the height along y (y is down)."""
    c = np.array([o.location - [0.0, o.dims[0] / 2, 0.0] for o in objs]).reshape(-1, 3)
    return c @ cam_to_ref[:3, :3].T + cam_to_ref[:3, 3]


def _written(run, seq="0000"):
    """(frame, objects, sidecar, cam_to_ref) of every written frame, in the recording's frame order."""
    rows = []
    for marker in sorted((run / "windows").glob("*.json")):
        info = json.loads(marker.read_text())
        for t, name in enumerate(info["frames"]):
            path = run / "sequences" / seq / "label_2" / f"{name}.txt"
            rows.append((read_label_file(path), read_sidecar(path), np.array(info["cam_to_ref"][t])))
    return rows


@pytest.mark.parametrize("which", ["live.rrd", "view.rrd"])
def test_recording_boxes_are_the_written_labels_in_the_reference_frame(sequence_run, which):
    rec = read_recording(sequence_run / which)
    rows = _written(sequence_run)
    assert rec.frames(BOXES) == list(range(12)) and len(rows) == 12
    assert sum(len(objs) for objs, _, _ in rows) > 20  # the check below is not vacuous
    for f, (objs, side, cam_to_ref) in enumerate(rows):
        got = np.array(rec.at(BOXES, "Boxes3D:centers", f)).reshape(-1, 3)
        np.testing.assert_allclose(got, _centres_by_hand(objs, cam_to_ref), atol=1e-5, err_msg=f"frame {f}")
        half = np.array(rec.at(BOXES, "Boxes3D:half_sizes", f)).reshape(-1, 3)
        np.testing.assert_allclose(half, [[o.dims[2] / 2, o.dims[0] / 2, o.dims[1] / 2] for o in objs] or
                                   np.zeros((0, 3)), atol=1e-5)
        labels = rec.at(BOXES, "Boxes3D:labels", f)
        assert [lab.split()[:3] for lab in labels] == [[o.type, f"#{i}", m] for o, i, m in
                                                       zip(objs, side["track_ids"], side["motion"])]
        assert rec.at(BOXES, "Boxes3D:class_ids", f) == side["track_ids"]


def test_live_recording_has_every_layer_frame_and_the_blueprint(sequence_run):
    rec = read_recording(sequence_run / "live.rrd")
    assert LIVE_ENTITIES <= rec.entities
    for entity in LIVE_ENTITIES - {"/world", "/world/clouds"}:
        assert rec.frames(entity) == list(range(12)), entity
    assert rec.frames("/world/clouds") == [0, 6]  # once per window
    assert rec.at("/world", "ViewCoordinates:xyz", None) is not None  # RDF, static
    assert 2 in rec.containers  # a horizontal container: the image views beside the 3D view
    assert ("2D", R.IMAGE) in rec.views and ("3D", R.WORLD) in rec.views
    # camera pose and trajectory: the marker's cam_to_ref
    info = json.loads(sorted((sequence_run / "windows").glob("*.json"))[1].read_text())
    cam = np.array(info["cam_to_ref"])
    np.testing.assert_allclose(rec.at("/world/camera", "Transform3D:translation", 9), [cam[3, :3, 3]], atol=1e-5)
    np.testing.assert_allclose(np.array(rec.at("/world/trajectory", "LineStrips3D:strips", 9)[0]), cam[:4, :3, 3],
                               atol=1e-5)
    assert np.array(rec.at("/world/camera/image/tracks/background", "Points2D:positions", 3)).shape[0] > 50


def test_truth_boxes_are_the_worlds_labels(world, sequence_run):
    rec = read_recording(sequence_run / "live.rrd")
    gt = read_tracking_labels(world / "sequences" / "0000" / "label_02.txt")
    rows = _written(sequence_run)
    for f in (0, 7):
        objs = [o for _, o in gt.get(f, []) if o.type != "DontCare"]
        assert objs
        got = np.array(rec.at("/world/truth", "Boxes3D:centers", f)).reshape(-1, 3)
        np.testing.assert_allclose(got, _centres_by_hand(objs, rows[f][2]), atol=1e-5)


def test_offline_view_places_static_clouds_as_the_live_run(sequence_run):
    """Clouds of static tracks sit where the live run put them (the fused reference frame is not
    written; the view infers it, module docstring of command_view); every cloud is there."""
    live, view = read_recording(sequence_run / "live.rrd"), read_recording(sequence_run / "view.rrd")
    # not written by a run: no masks (only their static colour table) and no depth maps in the view
    assert view.frames("/world/camera/image/masks") == [] and "/world/camera/image/depth" not in view.entities
    for f in (0, 6):
        a = np.array(live.at("/world/clouds", "Points3D:positions", f))
        b = np.array(view.at("/world/clouds", "Points3D:positions", f))
        assert a.shape == b.shape and len(a) > 100
        colours_a = np.array(live.at("/world/clouds", "Points3D:colors", f))
        # per track (a colour): static tracks are placed identically
        rows = _written(sequence_run)[f]
        static = {R.track_colour(i) for i, m in zip(rows[1]["track_ids"], rows[1]["motion"]) if m == "static"}
        packed = [((c >> 24) & 255, (c >> 16) & 255, (c >> 8) & 255) for c in colours_a]
        mask = np.array([p in static for p in packed])
        assert mask.sum() > 50
        np.testing.assert_allclose(a[mask], b[mask], atol=1e-5)


def test_object_layout_keyframe_and_relative_data(world, tmp_path, monkeypatch):
    """kitti-object layout: the live recording has every frame of the keyframe window with truth on each;
    at the keyframe its boxes are the written label file's. Labeled with --data relative to its folder,
    the view needs --data from elsewhere and says so."""
    monkeypatch.chdir(world.parent)
    out = tmp_path / "obj"
    assert _main("label", "--data", world.name, "--layout", "kitti-object", "--backend", "sim", "--preset", "clean",
                 "--out", out, "--frames", "5", "--limit", "1", "--rerun", out / "live.rrd") == 0
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit, match="pass --data"):
        _main("view", out, "--out", out / "view.rrd")
    assert _main("view", out, "--out", out / "view.rrd", "--data", world) == 0
    label = out / "training" / "label_2" / "000000.txt"
    k = read_sidecar(label)["frame_in_window"]
    cam = np.array(json.loads((out / "windows" / "object_000000.json").read_text())["cam_to_ref"])
    for which in ("live.rrd", "view.rrd"):
        rec = read_recording(out / which)
        assert rec.frames(BOXES) == list(range(5)) and rec.frames("/world/truth") == list(range(5))
        got = np.array(rec.at(BOXES, "Boxes3D:centers", k)).reshape(-1, 3)
        np.testing.assert_allclose(got, _centres_by_hand(read_label_file(label), cam[k]), atol=1e-5)
        assert len(rec.at("/world/truth", "Boxes3D:centers", k)) > 0
    assert "(keyframe)" in read_recording(out / "view.rrd").at("/info", "TextDocument:text", k)[0]


def test_view_refuses_a_folder_that_is_not_a_run(tmp_path):
    with pytest.raises(SystemExit, match="no finished window"):
        _main("view", tmp_path, "--out", tmp_path / "x.rrd")
