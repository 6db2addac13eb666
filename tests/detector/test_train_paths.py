"""One training path: every command reaches the one ``runner.fit`` with its flags applied; the typed
``model`` / ``pseudo`` / ``world`` sections fail naming the file and the field; ``predict`` takes
its frames as an argument; the run's log holds each line once and one line per epoch."""

from __future__ import annotations

import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from plot_train.train.config import DemoWorlds, PseudoConfig, config_from_dict, load_config

from .conftest import TINY_MODEL

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ROOT / "configs"


def _tiny(root: Path, **trainer) -> dict:
    return {"seed": 0, "model": dict(TINY_MODEL, num_classes=1),
            "data": {"root": str(root), "train_split": "all", "val_split": "all", "resolution": [128, 64],
                     "classes": ["Car"], "batch_size": 2, "num_workers": 0},
            "trainer": {"max_epochs": 1, "log_every_n_steps": 1, **trainer}, "eval": {"iou_thresholds": [0.5]}}


def _write(tmp_path: Path, values: dict, name: str = "cfg.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(values))
    return p


# ---------------------------------------------------------------- typed sections


def test_sections_are_typed_and_round_trip():
    from monodetr import MonoDETRConfig

    from plot_train.data.synthetic.config import WorldConfig
    from plot_train.plot.config import PlotConfig

    cfg = load_config(CONFIGS / "demo.yaml")
    assert isinstance(cfg.model, MonoDETRConfig) and cfg.model.d_model == 64 and cfg.model.backbone.name == "regnet_x_400mf"
    assert isinstance(cfg.pseudo, PseudoConfig) and isinstance(cfg.pseudo.plot, PlotConfig)
    assert cfg.pseudo.window == 20 and cfg.pseudo.perception["tracker"] == "flow"
    assert isinstance(cfg.world, DemoWorlds) and isinstance(cfg.world.quick.config, WorldConfig)
    # configs/demo.yaml: quick = 2 sequences of 40 frames at 416 x 128 from seed 2026, 20 epochs
    q = cfg.world.quick
    assert (q.sequences, q.seed, q.config.frames, q.config.width, q.config.height) == (2, 2026, 40, 416, 128)
    assert cfg.world.quick_epochs == 20 and cfg.world.full.sequences == 10
    # what train writes as OUT/config.yaml reads back to the same config
    again = config_from_dict(yaml.safe_load(yaml.safe_dump(cfg.to_dict())), where="saved")
    assert again == cfg
    # a config without pseudo / world sections: the label source's defaults, no world
    small = load_config(CONFIGS / "monodetr_small.yaml")
    assert small.world is None and small.pseudo.plot == PlotConfig() and small.pseudo.window_mode == "sequence"


def test_pseudo_plot_section_passes_the_same_labeler_settings():
    """The label source gets the whole PlotConfig now, not the YAML's overrides: same cache key."""
    from plot_train.plot.config import PlotConfig

    cfg = config_from_dict({"pseudo": {"plot": {"hungarian_iou": 0.5}}})
    assert cfg.pseudo.plot == PlotConfig().replace(hungarian_iou=0.5)
    assert PlotConfig.from_dict(cfg.pseudo.to_dict()["plot"]).to_dict() == \
        PlotConfig.from_dict({"hungarian_iou": 0.5}).to_dict()


@pytest.mark.parametrize("section, match", [
    ({"model": {"d_model": 48}}, r"bad\.yaml: model.*d_model"),
    ({"model": {"backbone": {"depth": 18}}}, r"bad\.yaml: model\.backbone.*depth"),
    ({"model": {"num_classes": 2}}, r"bad\.yaml: model\.num_classes is 2 but data\.classes has 3"),
    ({"model": [1, 2]}, r"bad\.yaml: model must be a mapping"),
    ({"pseudo": {"windows": 20}}, r"bad\.yaml: pseudo.*windows"),
    ({"pseudo": {"window": 0}}, r"bad\.yaml: pseudo\.window"),
    ({"pseudo": {"window_mode": "chunks"}}, r"bad\.yaml: pseudo\.window_mode"),
    ({"pseudo": {"plot": {"hungarian": 0.4}}}, r"bad\.yaml: pseudo\.plot.*hungarian"),
    ({"pseudo": {"perception": {"segmenter": "nope"}}}, r"bad\.yaml: pseudo: perception\.segmenter = 'nope'"),
    ({"pseudo": {"perception": {"depth_option": {}}}}, r"bad\.yaml: pseudo: unknown perception key.*depth_option"),
    ({"pseudo": {"perception": "sim"}}, r"bad\.yaml: pseudo\.perception must be a mapping"),
    ({"world": {"full": {"sequences": 2}}}, r"bad\.yaml: world needs full: and quick:.*missing \['quick'\]"),
    ({"world": {"full": {"sequences": 2}, "quick": {"frames": 4}}}, r"bad\.yaml: world\.quick: missing sequences"),
    ({"world": {"full": {"sequences": 2, "frame": 4}, "quick": {"sequences": 1}}}, r"bad\.yaml: world\.full.*frame"),
    ({"world": {"full": {"sequences": 2, "frames": 0}, "quick": {"sequences": 1}}},
     r"bad\.yaml: world\.full.*frames must be >= 1"),
    ({"world": {"full": {"sequences": 0}, "quick": {"sequences": 1}}}, r"bad\.yaml: world\.full\.sequences = 0"),
    ({"world": {"full": {"sequences": 1}, "quick": {"sequences": 1}, "quick_epochs": 0}},
     r"bad\.yaml: world\.quick_epochs = 0"),
])
def test_bad_section_names_the_file_and_field(tmp_path, section, match):
    with pytest.raises(ValueError, match=match):
        load_config(_write(tmp_path, section, "bad.yaml"))


def test_bad_section_is_a_one_line_cli_error(tmp_path, capsys):
    from plot_train.cli import main

    cfg = _write(tmp_path, {"pseudo": {"window": 0}}, "bad.yaml")
    assert main(["train", "--config", str(cfg), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "bad.yaml: pseudo.window" in err and "Traceback" not in err


# ---------------------------------------------------------------- overrides


def test_overrides_apply_to_their_fields():
    import argparse

    from plot_train.train.arguments import add_override_arguments, apply_overrides

    parser = argparse.ArgumentParser()
    add_override_arguments(parser)
    args = parser.parse_args(["--data", "/d", "--max-epochs", "3", "--devices", "2", "--seed", "7",
                              "--batch-size", "5", "--val-split", "v"])
    base = load_config(CONFIGS / "monodetr_small.yaml")
    cfg = apply_overrides(base, args)
    assert (cfg.data.root, cfg.data.batch_size, cfg.data.val_split) == ("/d", 5, "v")
    assert (cfg.trainer.max_epochs, cfg.trainer.devices, cfg.seed) == (3, "2", 7)
    assert cfg.data.train_split == base.data.train_split and cfg.trainer.precision == base.trainer.precision
    assert apply_overrides(base, parser.parse_args([])) == base  # nothing given, nothing changed
    with pytest.raises(ValueError, match="--epochs is not an override flag"):
        add_override_arguments(argparse.ArgumentParser(), flags=("--epochs",))


def test_limit_train_batches_counts_batches():
    from plot_train.train.arguments import batch_limit

    assert batch_limit("2") == 2 and isinstance(batch_limit("2"), int)
    assert batch_limit("0.25") == 0.25 and batch_limit("1.0") == 1.0
    with pytest.raises(Exception, match="fraction"):
        batch_limit("2.5")


def test_parse_devices():
    from plot_train.train.build import parse_devices

    assert parse_devices("2") == 2 and parse_devices("auto") == "auto" and parse_devices("0,1") == "0,1"


# ---------------------------------------------------------------- one fit


class _Reached(Exception):
    """Raised by the stand-in fit: the command got there (not a user error the CLI would swallow)."""


class _NoLabels:
    specs: dict = {}

    def __call__(self, frame_id):
        return []


@pytest.fixture
def fits(monkeypatch):
    """Replace the one fit (and the PLOT labeling before it) by stand-ins; returns the recorded calls."""
    from plot_train.train import experiment, runner

    calls = []

    def fake_fit(cfg, out_dir, **kwargs):
        calls.append((cfg, Path(out_dir), kwargs))
        raise _Reached

    monkeypatch.setattr(runner, "fit", fake_fit)
    monkeypatch.setattr(experiment, "label_split", lambda cfg, split, progress=None: (_NoLabels(), {"windows": 0}))
    return calls


def test_train_command_goes_through_fit(fits, synthetic_kitti, tmp_path):
    from plot_train.cli import main

    cfg = _write(tmp_path, _tiny(synthetic_kitti))
    with pytest.raises(_Reached):
        main(["train", "--config", str(cfg), "--out", str(tmp_path / "run"), "--max-epochs", "7", "--seed", "3",
              "--limit-train-batches", "2"])
    (got, out, kwargs), = fits
    assert (got.trainer.max_epochs, got.seed, out) == (7, 3, tmp_path / "run")
    assert kwargs["limit_train_batches"] == 2 and kwargs["train_label_source"] is None


@pytest.mark.parametrize("command", ["selftrain", "standalone"])
def test_plot_commands_go_through_fit(fits, synthetic_kitti, tmp_path, command):
    from plot_train.cli import main

    cfg = _write(tmp_path, _tiny(synthetic_kitti))
    with pytest.raises(_Reached):
        main([command, "--config", str(cfg), "--out", str(tmp_path / "run"), "--max-epochs", "5",
              "--batch-size", "3"])
    (got, out, kwargs), = fits
    assert (got.trainer.max_epochs, got.data.batch_size) == (5, 3)
    assert out == tmp_path / "run" / "seed_0" / "round_0"  # standalone is self-training's round 0
    assert isinstance(kwargs["train_label_source"], _NoLabels)


def test_demo_goes_through_fit(fits, monkeypatch, tmp_path):
    from plot_train.cli import main
    from plot_train.data.synthetic import writer

    monkeypatch.setattr(writer, "write_world", lambda *a, **k: {"object": {"keyframes": 0, "train": 0, "val": 0}})
    with pytest.raises(_Reached):
        main(["demo", "--quick", "--out", str(tmp_path / "demo")])
    (got, out, _), = fits
    assert got.trainer.max_epochs == 20 and got.trainer.check_val_every_n_epoch == 20  # demo.yaml quick_epochs
    assert got.data.root == str(tmp_path / "demo" / "world" / "object" / "training")
    assert got.pseudo.cache == str(tmp_path / "demo" / "label_cache") and out == tmp_path / "demo" / "seed_0" / "round_0"


def test_ablation_standalone_goes_through_fit(fits, monkeypatch, tmp_path):
    from plot_train.ablation import bench_set
    from plot_train.ablation.config import AblationConfig
    from plot_train.ablation.tables import Context, table_standalone

    monkeypatch.setattr(bench_set, "ensure_world", lambda *a, **k: tmp_path / "world")
    ctx = Context(config=AblationConfig(), out=tmp_path / "out", worlds=tmp_path / "worlds", log=lambda *a: None)
    with pytest.raises(_Reached):
        table_standalone(ctx)
    (got, out, _), = fits
    st = AblationConfig().standalone
    assert got.trainer.max_epochs == st.max_epochs and got.pseudo.window == AblationConfig().window
    assert got.data.root == str(tmp_path / "world" / "object" / "training")
    assert got.pseudo.cache == str(tmp_path / "out" / "standalone_run" / "label_cache")


def test_no_library_module_imports_a_command_module():
    import ast

    for path in (ROOT / "plot_train").rglob("*.py"):
        if path.name.startswith("command") or path.name in ("cli.py", "demo.py", "ablate.py"):
            continue
        tree = ast.parse(path.read_text())
        names = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module] + \
            [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        bad = [n for n in names if n.rsplit(".", 1)[-1].startswith("command") or n == "plot_train.cli"]
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


# ---------------------------------------------------------------- predict frames


def test_predict_takes_a_frame_list(synthetic_kitti):
    from plot_train.train.build import build_datamodule, build_module
    from plot_train.train.runner import predict

    cfg = config_from_dict(_tiny(synthetic_kitti))
    module = build_module(cfg)
    got = predict(module, cfg, ["000002", "000000"])
    assert list(got) == ["000002", "000000"]
    dm = build_datamodule(cfg, predict_frames=["000001"])
    dm.setup("predict")
    assert dm.predict_dataset.ids == ["000001"] and dm.val_dataset is None  # the val set is left alone
    dm = build_datamodule(cfg)
    dm.setup("predict")
    assert dm.predict_dataset.ids == ["000000", "000001", "000002", "000003"]  # the val split: all


# ---------------------------------------------------------------- readable logs


def test_epoch_lines_and_no_duplicates(synthetic_kitti, tmp_path):
    """A non-terminal run: every Lightning line once, no litlogger tip, no bar, one line per epoch
    (the AP on the validated epoch only: check_val_every_n_epoch 2 of 2 epochs)."""
    cfg = _write(tmp_path, _tiny(synthetic_kitti, max_epochs=2, check_val_every_n_epoch=2))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "models")])}
    proc = subprocess.run([sys.executable, "-m", "plot_train.cli", "train", "--config", str(cfg), "--out",
                           str(tmp_path / "run")], env=env, capture_output=True, text=True, timeout=600)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text[-3000:]
    assert text.count("GPU available:") == 1 and text.count("max_epochs=2` reached") == 1, text
    assert "litlogger" not in text and "litmodels" not in text
    assert "\r" not in text and not re.search(r"Epoch \d+/\d+", text)  # no progress bar outside a terminal
    lines = [ln for ln in text.splitlines() if "plot_train.train.progress" in ln]
    assert len(lines) == 2, text
    assert "epoch 1/2: loss " in lines[0] and "AP3d" not in lines[0] and "ETA" in lines[0]
    assert "epoch 2/2: loss " in lines[1] and "val/AP3d_R40/Car/0.5/moderate " in lines[1] and "ETA 0:00:00" in lines[1]


def test_configure_logging_drops_lightning_handler_and_tips():
    import lightning  # noqa: F401  (its import adds the handler)

    from plot_train.train.console import configure_logging

    configure_logging()
    configure_logging()  # idempotent
    assert not [h for h in logging.getLogger("lightning").handlers if type(h) is logging.StreamHandler]
    tip = logging.LogRecord("lightning.pytorch.utilities.rank_zero", logging.INFO, "", 0,
                            "💡 Tip: For seamless cloud logging, try installing litlogger", None, None)
    plain = logging.LogRecord("lightning.pytorch.utilities.rank_zero", logging.INFO, "", 0,
                              "GPU available: False, used: False", None, None)
    rank_zero = logging.getLogger("lightning.pytorch.utilities.rank_zero")
    assert not rank_zero.filter(tip) and rank_zero.filter(plain)
    assert len(rank_zero.filters) == 1
