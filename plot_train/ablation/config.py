"""Settings of the ablation bench: the fixed synthetic validation set and the table knobs.

Read from ``configs/ablation.yaml`` (a ``quick:`` section is merged over the rest with
``--quick``). Every field is validated here, so the tables never read raw dicts.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "ablation.yaml"


@dataclass(frozen=True)
class WorldSpec:
    """The validation worlds: one world folder per seed, each ``sequences_per_seed`` sequences of
    ``frames`` frames at ``width`` x ``height`` px with ``n_objects`` agents."""

    seeds: tuple[int, ...] = (101, 202, 303, 404)
    sequences_per_seed: int = 1
    frames: int = 42
    width: int = 621
    height: int = 188
    n_objects: int = 14


@dataclass(frozen=True)
class TimingSpec:
    """Tab. 4's time column: one sequence of ``frames`` frames per object count in ``objects``."""

    objects: tuple[int, ...] = (10, 20)
    frames: int = 21
    seed: int = 505


@dataclass(frozen=True)
class StandaloneSpec:
    """Tab. 5 (top): a world of its own with train and val sequences, and the detector config."""

    seed: int = 606
    sequences: int = 12
    frames: int = 42
    config: str = "configs/monodetr_small.yaml"
    max_epochs: int = 15


@dataclass(frozen=True)
class AblationConfig:
    """Everything a table needs besides its own rows (see configs/ablation.yaml)."""

    world: WorldSpec = field(default_factory=WorldSpec)
    window: int = 21
    frames_windows: tuple[int, ...] = (1, 3, 9, 21)
    perception_seed: int = 0
    preset: str = "default"  # sim perception preset of every table but noise (which sets its own per row)
    classes: tuple[str, ...] = ("Car", "Pedestrian")
    focal_errors: tuple[float, ...] = (0.0, 0.05, 0.10)
    timing: TimingSpec = field(default_factory=TimingSpec)
    standalone: StandaloneSpec = field(default_factory=StandaloneSpec)
    quick: bool = False

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _section(cls, data: Any, where: str):
    if data is None:
        return cls()
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping, got {type(data).__name__}")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; known: {sorted(known)}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return cls(**values)


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def config_from_dict(data: dict | None, *, quick: bool = False, source: str = "ablation config") -> AblationConfig:
    """Build and validate an AblationConfig; with ``quick`` the ``quick:`` section is merged in first."""
    data = dict(data or {})
    q = data.pop("quick", None) or {}
    if quick:
        if not isinstance(q, dict):
            raise ValueError(f"{source}: 'quick' must be a mapping")
        data = _merge(data, q)
    known = {f.name for f in dataclasses.fields(AblationConfig)} - {"quick"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {unknown}; known: {sorted(known)}")
    world = _section(WorldSpec, data.pop("world", None), f"{source}: world")
    timing = _section(TimingSpec, data.pop("timing", None), f"{source}: timing")
    standalone = _section(StandaloneSpec, data.pop("standalone", None), f"{source}: standalone")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    cfg = AblationConfig(world=world, timing=timing, standalone=standalone, quick=quick, **values)
    validate(cfg, source)
    return cfg


def validate(cfg: AblationConfig, source: str) -> None:
    """Raise ValueError naming the field of an out-of-range value."""
    w = cfg.world
    if not w.seeds:
        raise ValueError(f"{source}: world.seeds is empty")
    for name in ("sequences_per_seed", "frames", "n_objects"):
        if int(getattr(w, name)) < 1:
            raise ValueError(f"{source}: world.{name} = {getattr(w, name)} must be >= 1")
    if w.width < 64 or w.height < 32:
        raise ValueError(f"{source}: world resolution {w.width}x{w.height} too small (>= 64x32)")
    if cfg.window < 1 or any(int(n) < 1 for n in cfg.frames_windows):
        raise ValueError(f"{source}: window / frames_windows must be >= 1")
    if any(not 0 <= e < 0.5 for e in cfg.focal_errors):
        raise ValueError(f"{source}: focal_errors must lie in [0, 0.5)")
    from plot_train.perception.sim_presets import PRESETS

    if cfg.preset not in PRESETS:
        raise ValueError(f"{source}: preset {cfg.preset!r} is not a sim preset; known: {sorted(PRESETS)}")
    if cfg.standalone.sequences < 2 or cfg.standalone.max_epochs < 1:
        raise ValueError(f"{source}: standalone.sequences must be >= 2 (train and val) and max_epochs >= 1")
    if cfg.timing.frames < 1 or any(int(n) < 1 for n in cfg.timing.objects):
        raise ValueError(f"{source}: timing.frames / timing.objects must be >= 1")


def load_config(path: str | Path | None = None, *, quick: bool = False) -> AblationConfig:
    """Read the YAML file (default configs/ablation.yaml)."""
    import yaml

    path = Path(path) if path else DEFAULT_CONFIG
    if not path.is_file():
        raise ValueError(f"ablation config {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping")
    return config_from_dict(data, quick=quick, source=str(path))
