"""Settings of the ablation bench: the fixed synthetic validation set and the table knobs.

Read from ``configs/ablation.yaml`` (a ``quick:`` section is merged over the rest with
``--quick``; ``configs/ablation_classic.yaml`` is the bench before issue 15). Every field is
validated here, so the tables never read raw dicts.

The validation set has two kinds of worlds (``world:``): procedural ones, one folder per seed, of
``scene`` ``dense`` (KITTI-like traffic, the default of ``plot-train synth``) or ``classic`` (the
bench before issue 15); and, under ``world.replay``, worlds that replay KITTI tracking sequences
(their real objects and ego path, plot_train/data/synthetic/replay.py), one folder per sequence.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = REPO_ROOT / "configs" / "ablation.yaml"
SCENES = ("classic", "dense")  # as plot_train.data.synthetic.config.SCENES (kept import-free here)


@dataclass(frozen=True)
class ReplaySpec:
    """Worlds replayed from KITTI tracking: frames 0 .. ``frames`` - 1 of each of ``sequences``
    (four-digit names) from ``tracking_dir`` (a KITTI tracking ``training/`` folder with label_02/,
    oxts/ and calib/; relative paths are taken from the repository root); ``seed`` draws what the
    labels do not say (colours, scenery) and keys the sim perception's noise."""

    tracking_dir: str = "../shared/data/kitti_tracking/training"
    sequences: tuple[str, ...] = ()
    frames: int = 42
    seed: int = 700

    def path(self) -> Path:
        p = Path(self.tracking_dir)
        return p if p.is_absolute() else REPO_ROOT / p


@dataclass(frozen=True)
class WorldSpec:
    """The validation worlds: one procedural world folder per seed, each ``sequences_per_seed``
    sequences of ``frames`` frames at ``width`` x ``height`` px, of ``scene`` (``dense``: traffic
    drawn at ``density``; ``classic``: ``n_objects`` agents), and the ``replay`` worlds (rendered at
    the same size)."""

    seeds: tuple[int, ...] = (101, 202, 303, 404)
    sequences_per_seed: int = 1
    frames: int = 42
    width: int = 621
    height: int = 188
    n_objects: int = 14  # classic scene only
    scene: str = "dense"
    density: float = 1.0  # dense scene only
    replay: ReplaySpec = field(default_factory=ReplaySpec)

    def describe(self) -> str:
        """The set in words, for the table captions, e.g. '2 dense worlds (seeds [101, 202], 1 x 42
        frames) + KITTI tracking 0001, 0011 replayed (frames 0-41), 621x188 px'."""
        what = "objects" if self.scene == "classic" else "density"
        count = self.n_objects if self.scene == "classic" else self.density
        parts = []
        if self.seeds:
            plural = "s" if len(self.seeds) > 1 else ""
            parts.append(f"{len(self.seeds)} {self.scene} world{plural} (seeds {list(self.seeds)}, "
                         f"{self.sequences_per_seed} x {self.frames} frames, {what} {count})")
        r = self.replay
        if r.sequences:
            parts.append(f"KITTI tracking {', '.join(r.sequences)} replayed (frames 0-{r.frames - 1})")
        return " + ".join(parts) + f", {self.width}x{self.height} px"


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


def _world_section(data: Any, source: str) -> WorldSpec:
    if isinstance(data, dict) and "replay" in data:
        data = dict(data)
        replay = _section(ReplaySpec, data.pop("replay"), f"{source}: world.replay")
        if isinstance(replay.sequences, str) or not all(isinstance(n, str) for n in replay.sequences):
            # YAML reads 0011 as the octal number 9: a bare number is never trusted as a name
            raise ValueError(f"{source}: world.replay.sequences must be a list of quoted KITTI tracking sequence "
                             f"names (e.g. ['0001', '0011']), got {replay.sequences!r}")
        names = tuple(n.zfill(4) for n in replay.sequences)
        return dataclasses.replace(_section(WorldSpec, data, f"{source}: world"),
                                   replay=dataclasses.replace(replay, sequences=names))
    return _section(WorldSpec, data, f"{source}: world")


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
    world = _world_section(data.pop("world", None), source)
    timing = _section(TimingSpec, data.pop("timing", None), f"{source}: timing")
    standalone = _section(StandaloneSpec, data.pop("standalone", None), f"{source}: standalone")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    cfg = AblationConfig(world=world, timing=timing, standalone=standalone, quick=quick, **values)
    validate(cfg, source)
    return cfg


def validate(cfg: AblationConfig, source: str) -> None:
    """Raise ValueError naming the field of an out-of-range value."""
    _validate_world(cfg.world, source)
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


def _validate_world(w: WorldSpec, source: str) -> None:
    if not w.seeds and not w.replay.sequences:
        raise ValueError(f"{source}: world.seeds and world.replay.sequences are both empty: no validation world")
    for name in ("sequences_per_seed", "frames", "n_objects"):
        if int(getattr(w, name)) < 1:
            raise ValueError(f"{source}: world.{name} = {getattr(w, name)} must be >= 1")
    if w.width < 64 or w.height < 32:
        raise ValueError(f"{source}: world resolution {w.width}x{w.height} too small (>= 64x32)")
    if w.scene not in SCENES:
        raise ValueError(f"{source}: world.scene {w.scene!r} is not a scene; known: {list(SCENES)}")
    if not 0 < float(w.density) <= 5:
        raise ValueError(f"{source}: world.density = {w.density} must be in (0, 5]")
    r = w.replay
    if not r.sequences:
        return
    if int(r.frames) < 1:
        raise ValueError(f"{source}: world.replay.frames = {r.frames} must be >= 1")
    if len(set(r.sequences)) != len(r.sequences):
        raise ValueError(f"{source}: world.replay.sequences {list(r.sequences)} names a sequence twice")
    root = r.path()
    if not root.is_dir():
        raise ValueError(f"{source}: world.replay.tracking_dir {r.tracking_dir!r} is not a folder ({root}); it "
                         "must be a KITTI tracking training/ folder with label_02/, oxts/ and calib/")
    for name in r.sequences:
        missing = [k for k in ("label_02", "oxts", "calib") if not (root / k / f"{name}.txt").is_file()]
        if not name.isdigit() or missing:
            raise ValueError(f"{source}: world.replay.sequences: {name!r} has no {'/'.join(missing) or 'digit'} "
                             f"file(s) under {root}")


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
