"""The training configuration file (YAML): named sections, each a validated dataclass.

Sections: ``model`` (:class:`monodetr.MonoDETRConfig`), ``data``, ``augment``, ``optim``, ``trainer``,
``eval``, ``speed`` (switches that change speed, not results), ``pseudo`` (PLOT labels), ``world``
(the demo's synthetic world), plus ``seed``. Each is
parsed here once into a frozen dataclass; unknown keys and bad values anywhere are errors that name
the file and the field.
Defaults are MonoDETR's KITTI recipe (``configs/monodetr.yaml`` and ``kitti_dataset.py``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from monodetr.config import MonoDETRConfig

from plot_train.data.synthetic.config import WorldConfig

if TYPE_CHECKING:
    from plot_train.plot.config import PlotConfig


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
    """AdamW, step decay by ``decay_rate`` at ``decay_epochs`` (MonoDETR configs/monodetr.yaml);
    no weight decay on biases (official); ``decay_norms``: weight decay on the norm layers' scales
    too (True = official; see :func:`plot_train.train.lightning_module.parameter_groups`).
    ``ema_decay``: validate, checkpoint and finish with an exponential moving average of the weights
    (Lightning's ``EMAWeightAveraging``, updated every step with this decay; None = the raw weights,
    official). A short from-scratch run's last-epoch weights swing with the last few batches; the
    average over the last ~1 / (1 - decay) steps does not. ``warmup_epochs``: the learning rate
    rises from ``warmup_init_lr`` to ``lr`` along a half cosine over the first epochs, one value per
    epoch (MonoDETR ``lr_scheduler.warmup: True`` is 5 epochs from 1e-5, ``CosineWarmupLR`` in
    ``lib/helpers/scheduler_helper.py``; 0 = none, official). MonoDETR's trainer starts counting its
    step decays when the warmup ends, so there they fall ``warmup_epochs`` late; here
    ``decay_epochs`` count training epochs with or without a warmup."""

    lr: float = 2e-4
    weight_decay: float = 1e-4
    decay_rate: float = 0.1
    decay_epochs: tuple[int, ...] = (125, 165)
    grad_clip: float | None = None
    decay_norms: bool = True
    ema_decay: float | None = None
    warmup_epochs: int = 0
    warmup_init_lr: float = 1e-5

    def __post_init__(self) -> None:
        object.__setattr__(self, "decay_epochs", tuple(int(v) for v in self.decay_epochs))
        if int(self.warmup_epochs) != self.warmup_epochs or self.warmup_epochs < 0:
            raise ValueError(f"optim.warmup_epochs must be a whole number >= 0, got {self.warmup_epochs!r}")
        if self.warmup_epochs and not 0.0 <= float(self.warmup_init_lr) < float(self.lr):
            raise ValueError(f"optim.warmup_init_lr must be in [0, optim.lr = {self.lr}), got {self.warmup_init_lr!r}")
        if self.ema_decay is not None and not 0.0 < float(self.ema_decay) < 1.0:
            raise ValueError(f"optim.ema_decay must be in (0, 1) or null, got {self.ema_decay!r}")


@dataclass(frozen=True)
class TrainerConfig:
    """Lightning ``Trainer`` arguments, each field named as the argument it sets; ``devices`` is a
    string as YAML and the command line give it (``auto``, ``2``, ``0,1``)."""

    max_epochs: int = 195
    precision: str = "32-true"
    log_every_n_steps: int = 10
    check_val_every_n_epoch: int = 1
    accelerator: str = "auto"
    devices: str = "auto"
    num_nodes: int = 1
    strategy: str = "auto"


@dataclass(frozen=True)
class SpeedConfig:
    """CPU / GPU speed switches that leave the results unchanged up to float rounding (tested in
    tests/detector/test_speed_switches.py; measured by tools/bench_detector.py --ab):
    ``channels_last``: the backbone's weights and input in NHWC memory order (oneDNN / cuDNN
    convolutions without layout reorders); ``fused_optimizer``: AdamW as one fused kernel over all
    parameters instead of a loop of element-wise ops per tensor (``torch.optim.AdamW(fused=True)``)."""

    channels_last: bool = False
    fused_optimizer: bool = False


@dataclass(frozen=True)
class EvalConfig:
    """Validation KITTI AP: IoU thresholds (the paper reports 0.5 and 0.3) for every class."""

    iou_thresholds: tuple[float, ...] = (0.5, 0.3)

    def __post_init__(self) -> None:
        object.__setattr__(self, "iou_thresholds", tuple(float(v) for v in self.iou_thresholds))


@dataclass(frozen=True)
class PseudoConfig:
    """The ``pseudo:`` section: PLOT labels for ``--pseudo plot`` and the PLOT experiments.

    ``cache``: the label-cache folder shared by all workers / ranks (None: WORLD/label_cache);
    ``window_mode``: ``sequence`` | ``keyframe``; ``window``: frames per window (the paper: 20);
    ``plot``: the labeler's settings (the YAML holds overrides of its defaults); ``perception``:
    keyword arguments of :func:`plot_train.perception.registry.build_perception`, as validated by
    :func:`plot_train.perception.registry.perception_settings` (the registry owns their schema);
    ``labels_dir``: read pre-made ``plot-train label`` output instead of labeling.
    Defaults and range checks are :class:`plot_train.pseudo.source.PseudoSettings`' (one source).
    """

    cache: str | None
    window_mode: str
    window: int
    plot: PlotConfig
    perception: dict[str, Any]
    labels_dir: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The section as YAML holds it (``plot`` in full), read back to an equal section."""
        return {"cache": self.cache, "window_mode": self.window_mode, "window": self.window,
                "plot": self.plot.to_dict(), "perception": plain_values(self.perception), "labels_dir": self.labels_dir}


@dataclass(frozen=True)
class DemoWorld:
    """One synthetic world ``plot-train demo`` writes: ``sequences`` sequences drawn from ``seed``,
    each as ``config`` says (YAML: the :class:`WorldConfig` keys next to ``sequences`` and ``seed``)."""

    sequences: int
    seed: int
    config: WorldConfig

    def to_dict(self) -> dict[str, Any]:
        return {"sequences": self.sequences, "seed": self.seed, **self.config.to_dict()}


@dataclass(frozen=True)
class DemoWorlds:
    """The ``world:`` section, read by ``plot-train demo`` only: the ``full`` and the ``quick``
    world, and the training epochs of ``--quick`` (the config's own ``trainer.max_epochs`` otherwise)."""

    full: DemoWorld
    quick: DemoWorld
    quick_epochs: int = 4

    def to_dict(self) -> dict[str, Any]:
        return {"full": self.full.to_dict(), "quick": self.quick.to_dict(), "quick_epochs": self.quick_epochs}


@dataclass(frozen=True)
class TrainConfig:
    """A whole training config (module docstring); build it with :func:`load_config` /
    :func:`config_from_dict`, change it with :func:`replace`."""

    model: MonoDETRConfig = field(default_factory=MonoDETRConfig)
    data: DataConfig = field(default_factory=DataConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    speed: SpeedConfig = field(default_factory=SpeedConfig)
    seed: int = 444
    pseudo: PseudoConfig = field(default_factory=lambda: pseudo_from_dict(None, "default config"))
    # The synthetic world ``plot-train demo`` writes (configs/demo.yaml); other commands ignore it,
    # so the demo's config also serves ``train`` / ``standalone`` / ``selftrain`` on that world.
    world: DemoWorlds | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain YAML-able values of every field; :func:`config_from_dict` reads them back to an equal config."""
        simple = {f.name: plain_values(dataclasses.asdict(getattr(self, f.name)))
                  for f in dataclasses.fields(self) if f.name in _SIMPLE_SECTIONS}
        return {"model": plain_values(self.model.to_dict()), **simple, "seed": self.seed, "pseudo": self.pseudo.to_dict(),
                "world": None if self.world is None else self.world.to_dict()}


def plain_values(v: Any) -> Any:
    """``v`` as plain YAML-able values: tuples as lists, dicts copied."""
    if isinstance(v, dict):
        return {k: plain_values(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [plain_values(x) for x in v]
    return v


def _mapping(values: Any, where: str) -> dict[str, Any]:
    if values is None:
        return {}
    if not isinstance(values, dict):
        raise ValueError(f"{where} must be a mapping, got {type(values).__name__}")
    return dict(values)


def _build(cls: type, values: Any, where: str) -> Any:
    values = _mapping(values, where)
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


_SIMPLE_SECTIONS = ("data", "augment", "optim", "trainer", "eval", "speed")
_NESTED = {(TrainConfig, "data"): DataConfig, (TrainConfig, "augment"): AugmentConfig,
           (TrainConfig, "optim"): OptimConfig, (TrainConfig, "trainer"): TrainerConfig,
           (TrainConfig, "eval"): EvalConfig, (TrainConfig, "speed"): SpeedConfig, (DataConfig, "filters"): FilterConfig}


def model_from_dict(values: Any, where: str) -> MonoDETRConfig:
    """The ``model:`` section (:func:`monodetr.config_from_dict`); errors name ``where`` and the key."""
    from monodetr import config_from_dict as monodetr_config

    try:
        return monodetr_config(_mapping(values, f"{where}: model"), where=f"{where}: model")
    except (TypeError, ValueError) as e:
        # unknown keys name ``where`` already; range checks (``__post_init__``) name the field only
        raise ValueError(str(e) if where in str(e) else f"{where}: {e}") from e


def pseudo_from_dict(values: Any, where: str) -> PseudoConfig:
    """The ``pseudo:`` section, with the defaults and checks of
    :class:`plot_train.pseudo.source.PseudoSettings`; errors name ``where`` and the field."""
    from plot_train.perception.arguments import perception_settings
    from plot_train.plot.config import PlotConfig
    from plot_train.pseudo.source import PseudoSettings

    settings = PseudoSettings.from_dict(_mapping(values, f"{where}: pseudo"), where=f"{where}: pseudo")
    plot = PlotConfig.from_dict(_mapping(settings.plot, f"{where}: pseudo.plot"), source=f"{where}: pseudo.plot")
    perception = perception_settings(_mapping(settings.perception, f"{where}: pseudo.perception"),
                                     source=f"{where}: pseudo")
    return PseudoConfig(cache=settings.cache, window_mode=settings.window_mode, window=int(settings.window),
                        plot=plot, perception=perception, labels_dir=settings.labels_dir)


def _demo_world(values: Any, where: str) -> DemoWorld:
    values = _mapping(values, where)
    if "sequences" not in values:
        raise ValueError(f"{where}: missing sequences (how many sequences the world holds)")
    sequences, seed = values.pop("sequences"), values.pop("seed", 0)
    known = {f.name for f in dataclasses.fields(WorldConfig)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"unknown key(s) in {where}: {', '.join(unknown)} "
                         f"(known: sequences, seed, {', '.join(sorted(known))})")
    try:
        world = DemoWorld(sequences=int(sequences), seed=int(seed), config=WorldConfig(**values))
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: {e}") from e
    if world.sequences < 1:
        raise ValueError(f"{where}.sequences = {world.sequences}: must be >= 1")
    return world


def world_from_dict(values: Any, where: str) -> DemoWorlds | None:
    """The demo's ``world:`` section (None when absent or empty); errors name ``where`` and the field."""
    values = _mapping(values, f"{where}: world")
    if not values:
        return None
    missing = [k for k in ("full", "quick") if k not in values]
    unknown = sorted(set(values) - {"full", "quick", "quick_epochs"})
    if missing or unknown:
        raise ValueError(f"{where}: world needs full: and quick: entries (and optionally quick_epochs:); "
                         f"missing {missing}, unknown {unknown}")
    epochs = int(values.get("quick_epochs", 4))
    if epochs < 1:
        raise ValueError(f"{where}: world.quick_epochs = {epochs}: must be >= 1")
    return DemoWorlds(full=_demo_world(values["full"], f"{where}: world.full"),
                      quick=_demo_world(values["quick"], f"{where}: world.quick"), quick_epochs=epochs)


def config_from_dict(values: dict[str, Any], where: str = "config") -> TrainConfig:
    """Validate a whole config dict -> TrainConfig; every section is parsed here, once."""
    values = _mapping(values, where)
    typed = {"model": model_from_dict(values.pop("model", None), where),
             "pseudo": pseudo_from_dict(values.pop("pseudo", None), where),
             "world": world_from_dict(values.pop("world", None), where)}
    cfg = dataclasses.replace(_build(TrainConfig, values, where), **typed)
    if cfg.model.num_classes != len(cfg.data.classes):
        raise ValueError(f"{where}: model.num_classes is {cfg.model.num_classes} but data.classes has "
                         f"{len(cfg.data.classes)} names {cfg.data.classes}")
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
