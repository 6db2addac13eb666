"""The training configuration file (YAML): named sections, each a validated dataclass.

Sections: ``model`` (see :mod:`monodetr.config`), ``data``, ``augment``, ``optim``, ``trainer``,
``eval``, plus ``seed``. Unknown keys anywhere are errors that name the file and the key.
Defaults are MonoDETR's KITTI recipe (``configs/monodetr.yaml`` and ``kitti_dataset.py``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class FilterConfig:
    """Which labelled objects become training targets (MonoDETR ``kitti_dataset.py``): the class is
    listed; KITTI level not 'UnKnown' (truncation <= 0.5, occlusion <= 2, 2D height >= 25 px, as
    ``kitti_utils.get_kitti_obj_level``); depth z in [2, 65] m; the projected 3D centre inside the
    network image; the 2D box containing it (l, r, t, b >= 0)."""

    min_depth: float = 2.0
    max_depth: float = 65.0
    max_truncation: float = 0.5
    max_occlusion: int = 2
    min_height: float = 25.0


@dataclass(frozen=True)
class DataConfig:
    """``root``: the KITTI object folder holding ``image_2``, ``calib``, ``label_2`` (e.g.
    ``.../training``); split files are read from ``root/ImageSets/<split>.txt`` or
    ``root/../ImageSets/<split>.txt``; split ``all`` (or a missing ``ImageSets`` with ``all``)
    means every image. ``resolution`` is the network input (W, H), multiples of 32."""

    root: str = "data/kitti/training"
    train_split: str = "train"
    val_split: str = "val"
    resolution: tuple[int, int] = (1280, 384)
    classes: tuple[str, ...] = ("Car", "Pedestrian", "Cyclist")
    batch_size: int = 16
    num_workers: int = 4
    filters: FilterConfig = field(default_factory=FilterConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "resolution", tuple(int(v) for v in self.resolution))
        object.__setattr__(self, "classes", tuple(self.classes))
        if len(self.resolution) != 2 or any(v % 32 for v in self.resolution):
            raise ValueError(f"data.resolution must be (W, H), multiples of 32; got {self.resolution}")


@dataclass(frozen=True)
class AugmentConfig:
    """Training augmentations (MonoDETR KITTI values): photometric distortion (SSD-style brightness
    / contrast / saturation / hue), horizontal flip with probability 0.5, random scale and shift
    with probability 0.5 (scale ~ N(1, 0.05) clipped to [0.95, 1.05], shift ~ N(0, 0.05) of the
    image size clipped to +-0.1); depth targets multiplied by the scale."""

    enabled: bool = True
    photometric: bool = True
    flip_prob: float = 0.5
    crop_prob: float = 0.5
    scale: float = 0.05
    shift: float = 0.05


@dataclass(frozen=True)
class OptimConfig:
    """AdamW, step decay by ``decay_rate`` at ``decay_epochs`` (MonoDETR configs/monodetr.yaml)."""

    lr: float = 2e-4
    weight_decay: float = 1e-4
    decay_rate: float = 0.1
    decay_epochs: tuple[int, ...] = (125, 165)
    grad_clip: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "decay_epochs", tuple(int(v) for v in self.decay_epochs))


@dataclass(frozen=True)
class TrainerConfig:
    max_epochs: int = 195
    precision: str = "32-true"
    log_every_n_steps: int = 10
    check_val_every_n_epoch: int = 1
    accelerator: str = "auto"
    devices: str = "auto"
    num_nodes: int = 1
    strategy: str = "auto"


@dataclass(frozen=True)
class EvalConfig:
    """Validation KITTI AP: IoU thresholds (the paper reports 0.5 and 0.3) for every class."""

    iou_thresholds: tuple[float, ...] = (0.5, 0.3)

    def __post_init__(self) -> None:
        object.__setattr__(self, "iou_thresholds", tuple(float(v) for v in self.iou_thresholds))


@dataclass(frozen=True)
class TrainConfig:
    model: dict[str, Any] = field(default_factory=dict)
    data: DataConfig = field(default_factory=DataConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    seed: int = 444
    # PLOT labels for ``--pseudo plot`` (cache, windows, labeler and perception settings), validated
    # by :class:`plot_train.pseudo.source.PseudoSettings`; empty = its defaults.
    pseudo: dict[str, Any] = field(default_factory=dict)
    # The synthetic world ``plot-train demo`` writes (configs/demo.yaml); other commands ignore it,
    # so the demo's config also serves ``train`` / ``standalone`` / ``selftrain`` on that world.
    world: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return _plain(dataclasses.asdict(self))


def _plain(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def _build(cls: type, values: Any, where: str) -> Any:
    if not isinstance(values, dict):
        raise TypeError(f"{where} must be a mapping, got {type(values).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ValueError(f"unknown key(s) in {where}: {', '.join(unknown)} (known: {', '.join(sorted(fields))})")
    kwargs = {}
    for k, v in values.items():
        sub = _NESTED.get((cls, k))
        kwargs[k] = _build(sub, v, f"{where}.{k}") if sub else v
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: {e}") from e


_NESTED = {(TrainConfig, "data"): DataConfig, (TrainConfig, "augment"): AugmentConfig,
           (TrainConfig, "optim"): OptimConfig, (TrainConfig, "trainer"): TrainerConfig,
           (TrainConfig, "eval"): EvalConfig, (DataConfig, "filters"): FilterConfig}


def config_from_dict(values: dict[str, Any], where: str = "config") -> TrainConfig:
    """Validate a whole config dict (the model section too) -> TrainConfig."""
    from monodetr import config_from_dict as model_from_dict

    cfg = _build(TrainConfig, dict(values or {}), where)
    model_from_dict(cfg.model, where=f"{where}: model")  # validate now, fail early
    if cfg.pseudo:
        from plot_train.pseudo.source import PseudoSettings

        PseudoSettings.from_dict(cfg.pseudo, where=f"{where}: pseudo")
    return cfg


def load_config(path: str | Path) -> TrainConfig:
    """Read and validate a YAML training config; errors name the file."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    with open(path) as f:
        values = yaml.safe_load(f) or {}
    return config_from_dict(values, where=str(path))


def replace(cfg: TrainConfig, section: str, **changes: Any) -> TrainConfig:
    """A copy of ``cfg`` with fields of one section changed (command-line overrides)."""
    changes = {k: v for k, v in changes.items() if v is not None}
    if not changes:
        return cfg
    return dataclasses.replace(cfg, **{section: dataclasses.replace(getattr(cfg, section), **changes)})
