"""The registry as the one plugin point: a backend class registers itself and ``plot-train label``
offers, checks and runs it. The example is docs/add_a_backend.md's ``npy-depth``
(tests/perception/example_npy_depth.py, quoted there whole)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from plot_train.perception.registry import DEPTHS, REGISTRIES, SEGMENTERS, TRACKERS

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.data.synthetic.writer import write_world

    out = tmp_path_factory.mktemp("world") / "w"
    write_world(out, sequences=1, seed=5, config=WorldConfig(width=416, height=128, frames=6, n_objects=6, threads=1),
                log=lambda *a, **k: None)
    return out


@pytest.fixture
def npy_depth():
    """The example backend, registered for one test (the registries are process-wide)."""
    from tests.perception.example_npy_depth import NpyFolderDepth

    DEPTHS.register(NpyFolderDepth)  # importing registered it; again after an earlier test removed it
    yield NpyFolderDepth
    DEPTHS.unregister("npy-depth")


def _depth_class(name: str, **overrides):
    attrs = {"name": name, "help": "a test depth", "weights": (), "needs": (), "monocular": True,
             "estimates_intrinsics": False, "build": classmethod(lambda cls, options, context: cls())}
    attrs.update(overrides)
    return type("AnotherDepth", (), {k: v for k, v in attrs.items() if v is not None})


def test_the_docs_show_the_tested_example_whole():
    doc = (ROOT / "docs" / "add_a_backend.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", doc, flags=re.S)
    assert (ROOT / "tests" / "perception" / "example_npy_depth.py").read_text() in blocks
    assert "add_a_backend.md" in (ROOT / "docs" / "label_your_own_video.md").read_text()


def test_a_registered_backend_is_a_command_line_choice(npy_depth, capsys):
    from plot_train.cli import build_parser

    argv = ["label", "--data", "d", "--layout", "video", "--out", "o", "--depth", "npy-depth"]
    assert build_parser().parse_args(argv).depth == "npy-depth"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["label", "--help"])
    assert re.search(r"--depth \{[a-z,-]*npy-depth[a-z,-]*\}", capsys.readouterr().out)
    with pytest.raises(SystemExit):
        build_parser().parse_args(["label", "--list-backends"])
    listing = capsys.readouterr().out
    assert f"  npy-depth     {npy_depth.help} [monocular]" in listing.splitlines()
    assert "    moge/model.pt     MoGe-2 checkpoint" in listing  # the weights layout, from the declarations
    DEPTHS.unregister("npy-depth")
    with pytest.raises(SystemExit):  # gone from the registry: no longer a choice
        build_parser().parse_args(argv)
    DEPTHS.register(npy_depth)


def test_video_accepts_a_registered_monocular_depth(npy_depth, tmp_path):
    import argparse

    from plot_train.plot.command import add_arguments
    from plot_train.plot.command_backends import resolve_perception

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(["--layout", "video", "--data", str(tmp_path), "--out", "o", "--segmenter", "none",
                              "--depth", "npy-depth", "--depth-option", f"path={tmp_path}"])
    kw = resolve_perception(args, None, synthetic=False, layout="video")
    assert (kw["segmenter"], kw["depth"], kw["tracker"]) == ("none", "npy-depth", "flow")
    assert kw["depth_options"] == {"path": str(tmp_path)}
    args = parser.parse_args(["--layout", "video", "--data", str(tmp_path), "--out", "o", "--depth", "lidar"])
    with pytest.raises(SystemExit, match=re.escape("video needs --depth hf-depth|unidepth|moge|npy-depth")):
        resolve_perception(args, None, synthetic=False, layout="video")


def test_the_registered_depth_labels_a_synthetic_window(world, npy_depth, tmp_path, capsys):
    """With the world's exact depth saved as .npy, ``npy-depth`` gives the labels and poses the
    noiseless sim depth gives (the same metres reach PLOT); only the provenance names differ."""
    from plot_train.cli import main
    from plot_train.data.kitti.sidecar import read_sidecar

    npy = tmp_path / "npy" / "0000"
    npy.mkdir(parents=True)
    for f in sorted((world / "sequences" / "0000" / "depth").glob("*.npy")):
        np.save(npy / f.name, np.load(f))
    base = ["label", "--data", str(world), "--layout", "synthetic", "--frames", "6", "--segmenter", "sim",
            "--tracker", "sim", "--preset", "clean"]
    assert main(base + ["--depth", "npy-depth", "--depth-option", f"path={tmp_path / 'npy'}",
                        "--out", str(tmp_path / "npy_out")]) == 0
    assert main(base + ["--depth", "sim", "--out", str(tmp_path / "sim_out")]) == 0
    capsys.readouterr()
    got = sorted((tmp_path / "npy_out" / "sequences" / "0000" / "label_2").glob("*.txt"))
    want = sorted((tmp_path / "sim_out" / "sequences" / "0000" / "label_2").glob("*.txt"))
    assert [f.name for f in got] == [f.name for f in want] and len(got) == 6
    assert sum(len(f.read_text().splitlines()) for f in got) >= 3  # boxes were made
    assert [f.read_text() for f in got] == [f.read_text() for f in want]
    poses = "sequences/0000/poses.txt"
    assert (tmp_path / "npy_out" / poses).read_text() == (tmp_path / "sim_out" / poses).read_text()
    depth = read_sidecar(got[0])["provenance"]["perception"]["depth"]
    assert depth == {"name": "npy-depth", "folder": str((tmp_path / "npy").resolve())}
    assert "| depth | npy-depth |" in (tmp_path / "npy_out" / "report.md").read_text()


def test_a_key_registered_twice_names_both_classes(npy_depth):
    with pytest.raises(ValueError, match=r"depth backend key 'npy-depth' is registered twice: by "
                                         r"tests\.perception\.example_npy_depth\.NpyFolderDepth and by "
                                         r"tests\.perception\.test_add_a_backend\.AnotherDepth"):
        DEPTHS.register(_depth_class("npy-depth"))
    with pytest.raises(ValueError, match=r"by plot_train\.perception\.depth_models\.MoGeDepth and by"):
        DEPTHS.register(_depth_class("moge"))
    assert DEPTHS.get("npy-depth") is npy_depth and DEPTHS.get("moge").__name__ == "MoGeDepth"


def test_a_backend_must_declare_what_the_command_line_reads():
    with pytest.raises(TypeError, match=r"AnotherDepth \('my-depth'\) does not declare \['monocular'\]"):
        DEPTHS.register(_depth_class("my-depth", monocular=None))
    with pytest.raises(TypeError, match="name must be a lowercase key"):
        DEPTHS.register(_depth_class("My_Depth"))
    with pytest.raises(TypeError, match=r"unknown needs \['gpu'\]"):
        DEPTHS.register(_depth_class("my-depth", needs=("gpu",)))
    with pytest.raises(TypeError, match="tuple of WeightSpec"):
        DEPTHS.register(_depth_class("my-depth", weights=("my-depth/",)))
    assert "my-depth" not in DEPTHS


def test_backends_of_an_installed_package_come_from_its_entry_point(monkeypatch):
    import importlib.metadata

    from plot_train.perception import registry

    cls = _depth_class("ep-depth")

    class EntryPoint:
        def __init__(self, name, load):
            self.name, self.value, self.load = name, f"{name}_pkg.depth", load

    def entry_points(group):
        assert group == "plot_train.perception"
        return [EntryPoint("mine", lambda: DEPTHS.register(cls))]

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)
    monkeypatch.setattr(registry, "_discovered", False)
    try:
        assert "ep-depth" in DEPTHS
    finally:
        DEPTHS.unregister("ep-depth")

    def broken():
        raise ModuleNotFoundError("No module named 'broken_pkg'")

    monkeypatch.setattr(importlib.metadata, "entry_points", lambda group: [EntryPoint("broken", broken)])
    monkeypatch.setattr(registry, "_discovered", False)
    with pytest.raises(ImportError, match="entry point broken = broken_pkg.depth failed to import"):
        DEPTHS.keys()
    monkeypatch.setattr(registry, "_discovered", True)


def test_convention_key_is_name_and_identity_names_predate_the_registry(world):
    from plot_train.perception.flow import FlowTracker
    from plot_train.perception.registry import build_perception

    for reg in REGISTRIES.values():
        for key in reg:
            assert reg.get(key).name == key
    assert set(SEGMENTERS) >= {"none", "boxes", "grounded-sam", "sim"}
    assert set(TRACKERS) >= {"flow", "cotracker", "alltracker", "sim"}
    # the names label-cache keys and sidecars hold: changing them would orphan every cache entry
    ident = build_perception(segmenter="sim", depth="sim", tracker="sim", world=world).identity()
    names = [ident[p]["name"] for p in ("segmenter", "depth", "tracker")]
    assert names == ["sim-segmenter", "sim-depth", "sim-tracker"]
    assert FlowTracker().identity()["name"] == "flow-dis"


def test_declarations_of_the_shipped_depths():
    monocular = {k for k in DEPTHS if DEPTHS.get(k).monocular}
    estimates = {k for k in DEPTHS if DEPTHS.get(k).estimates_intrinsics}
    assert monocular == {"hf-depth", "unidepth", "moge"}  # what a video can use (no LiDAR, no synthetic truth)
    assert estimates == {"unidepth", "moge", "sim"}
    assert DEPTHS.get("lidar").needs == ("sequences",) and DEPTHS.get("sim").needs == ("world",)
    assert SEGMENTERS.get("boxes").needs == ("boxes",)


def test_registering_imports_no_model_package():
    code = ("import sys\nfrom plot_train.perception.registry import DEPTHS, SEGMENTERS, TRACKERS\n"
            "n = len(DEPTHS) + len(SEGMENTERS) + len(TRACKERS)\n"
            "heavy = sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'transformers', 'cv2', 'open3d', "
            "'lightning', 'cotracker', 'unidepth', 'moge'})\n"
            "print(n, heavy)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split()[0] == "13" and out.strip().endswith("[]"), out


def test_one_default_perception_and_the_training_exception():
    from plot_train.perception.registry import default_backends, shorthand_perception
    from plot_train.pseudo.source import PseudoSettings

    assert default_backends(synthetic=True) == {"segmenter": "sim", "depth": "sim", "tracker": "sim"}
    assert default_backends(synthetic=False) == {"segmenter": "none", "depth": "lidar", "tracker": "flow"}
    assert default_backends(synthetic=False, has_boxes=True)["segmenter"] == "boxes"
    # training labels the synthetic world with the flow tracker, as it did before the registry
    old = {"segmenter": "sim", "depth": "sim", "tracker": "flow", "segmenter_options": {"preset": "default"},
           "depth_options": {"preset": "default"}}
    assert PseudoSettings().perception == old == shorthand_perception("flow", synthetic=True, preset="default")
