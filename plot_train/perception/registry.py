"""Build perception backends from a name and options: the one function ``plot-train label`` calls.

Every backend sits behind a lazy import (nothing heavy is imported here at module top), and every
real model reads its weights from one local folder (``--weights DIR``) with this layout::

    DIR/
      grounding-dino/   Hugging Face folder of GroundingDINO (config.json, model.safetensors,
                        preprocessor/processor config, tokenizer files), e.g. a local copy of
                        IDEA-Research/grounding-dino-base                     -> segmenter grounded-sam
      sam/              Hugging Face folder of SAM (SamModel + SamProcessor), e.g. facebook/sam-vit-huge
      depth/            Hugging Face folder of a *metric* depth model (AutoModelForDepthEstimation),
                        e.g. depth-anything/Depth-Anything-V2-Metric-Outdoor-Large-hf  -> depth hf-depth
      unidepth/         UniDepthV2 folder as written by its from_pretrained (config.json +
                        model.safetensors), e.g. lpiccinelli/unidepth-v2-vitl14       -> depth unidepth
      moge/model.pt     MoGe-2 checkpoint, e.g. Ruicheng/moge-2-vitl-normal/model.pt  -> depth moge
      cotracker3.pth    CoTracker3 offline checkpoint (scaled_offline.pth)           -> tracker cotracker
      alltracker.pth    AllTracker checkpoint (aharley/alltracker alltracker.pth)      -> tracker alltracker

Any of these can be overridden per backend with the option ``path`` (e.g. ``depth_options={"path": ...}``).
A missing package or weight file raises :class:`BackendUnavailable` once, naming what to
``pip install`` or where the file goes; nothing falls back to another model.

Names:
    segmenter: sim, boxes, grounded-sam, none (no detector: camera motion and tracks only)
    depth:     sim, lidar, hf-depth, unidepth, moge
    tracker:   sim, flow, cotracker, alltracker
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

SEGMENTERS = ("sim", "boxes", "grounded-sam", "none")
DEPTHS = ("sim", "lidar", "hf-depth", "unidepth", "moge")
TRACKERS = ("sim", "flow", "cotracker", "alltracker")

# Where each real backend's weights live inside --weights DIR (see the module docstring).
WEIGHT_LAYOUT: dict[str, str] = {
    "grounding-dino": "grounding-dino",
    "sam": "sam",
    "hf-depth": "depth",
    "unidepth": "unidepth",
    "moge": "moge/model.pt",
    "cotracker": "cotracker3.pth",
    "alltracker": "alltracker.pth",
}


class BackendUnavailable(RuntimeError):
    """A perception backend cannot run here: its package is not installed or a weight file is
    missing. The message names the ``pip install`` command or the path the file must be at."""


def require_package(module: str, backend: str, install: str) -> Any:
    """Import ``module`` or raise BackendUnavailable naming ``install`` (a pip command or steps)."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise BackendUnavailable(
            f"perception backend '{backend}' needs the Python package '{module.split('.')[0]}', which is "
            f"not importable ({exc}). Install it with: {install}"
        ) from exc


def weight_path(key: str, *, weights: str | Path | None, path: str | Path | None = None,
                backend: str | None = None, must_contain: str | None = None) -> Path:
    """The local weight path of ``key`` (a WEIGHT_LAYOUT key): ``path`` if given, else
    ``weights / WEIGHT_LAYOUT[key]``. Raises BackendUnavailable naming the expected location when
    it does not exist (or, for a folder, lacks ``must_contain``)."""
    backend = backend or key
    sub = WEIGHT_LAYOUT[key]
    if path is not None:
        p = Path(path).expanduser()
        where = f"option path={p}"
    elif weights is not None:
        p = Path(weights).expanduser() / sub
        where = f"--weights {Path(weights).expanduser()} (expected {sub} inside it)"
    else:
        raise BackendUnavailable(
            f"perception backend '{backend}' needs local weights: pass --weights DIR with DIR/{sub} "
            f"(see plot_train/perception/registry.py for the layout), or the option path=..."
        )
    if not p.exists():
        raise BackendUnavailable(
            f"perception backend '{backend}': weights not found at {p} (from {where}). Put the "
            f"{'folder' if '.' not in Path(sub).name else 'file'} there; layout: DIR/{sub}"
        )
    if must_contain is not None and p.is_dir() and not (p / must_contain).exists():
        raise BackendUnavailable(
            f"perception backend '{backend}': {p} has no {must_contain}; it must be a model folder "
            f"as written by save_pretrained (layout: DIR/{sub}/{must_contain})"
        )
    return p


def resolve_device(device: str | None) -> str:
    """``auto`` / None -> ``cuda`` when torch sees a GPU, else ``cpu``; anything else unchanged."""
    if device in (None, "auto"):
        import torch

        return "cuda" if torch.cuda.is_available() else "cpu"
    return str(device)


# --------------------------------------------------------------------------- the factories
def _lazy(module: str, cls: str) -> Callable[..., Any]:
    """The class ``module.cls``, imported only when a backend of that name is built."""

    def get() -> Any:
        return getattr(importlib.import_module(module), cls)

    return get


def _construct(cls: Any, kwargs: dict, backend: str) -> Any:
    """``cls(**kwargs)`` with a clear error naming the backend and its accepted options."""
    try:
        return cls(**kwargs)
    except TypeError as exc:
        try:
            accepted = [p for p in inspect.signature(cls).parameters if p not in ("self", "args", "kwargs")]
        except (TypeError, ValueError):
            accepted = []
        raise ValueError(f"perception backend '{backend}': bad options {sorted(kwargs)}: {exc}; "
                         f"accepted: {accepted}") from exc


def _build_boxes(opts: dict, depth_backend: Any):
    """The ``boxes`` segmenter: options boxes=PATH (folder or MOT det.txt), cls, frame_offset,
    min_score, cache_size, and BoxMaskConfig fields (bin_rel, sep_frac, bridge_bins, min_mode_frac,
    min_samples, min_mask_frac, erode_frac)."""
    mod = importlib.import_module("plot_train.perception.boxes")
    path = opts.pop("boxes", None) or opts.pop("path", None)
    if path is None:
        raise ValueError("segmenter 'boxes' needs the option boxes=PATH (a folder of KITTI label_2-style "
                         "files, one per frame, or a MOT det.txt)")
    path = Path(path).expanduser()
    mot = {k: opts.pop(k) for k in ("cls", "frame_offset") if k in opts}
    if path.is_file():
        source = mod.MotDetections(path, **mot)
    elif path.is_dir():
        if mot:
            raise ValueError(f"segmenter 'boxes': options {sorted(mot)} apply to a MOT det.txt, not a folder")
        source = mod.KittiBoxFolder(path)
    else:
        raise FileNotFoundError(f"segmenter 'boxes': boxes path not found: {path}")
    fields = {f for f in getattr(mod.BoxMaskConfig, "__dataclass_fields__", {})}
    cfg = {k: opts.pop(k) for k in list(opts) if k in fields}
    config = mod.BoxMaskConfig(**cfg) if cfg else None
    return _construct(mod.BoxSegmenter, {"boxes": source, "depth": depth_backend, "config": config, **opts}, "boxes")


def _build_sim(cls_name: str, world: str | Path | None, opts: dict):
    """A ``sim`` backend of plot_train.perception.sim, looking frames up in the synthetic ``world``."""
    if world is None:
        raise ValueError(f"perception backend 'sim' ({cls_name}) needs world=... (the synthetic world folder "
                         f"written by plot-train synth)")
    cls = _lazy("plot_train.perception.sim", cls_name)()
    return _construct(cls, {"world": world, **opts}, "sim")


def _need(context: Mapping[str, Any], key: str, backend: str, why: str) -> Any:
    if context.get(key) is None:
        raise ValueError(f"perception backend '{backend}' needs {key}=... ({why})")
    return context[key]


def build_segmenter(name: str, *, weights: str | Path | None = None, device: str = "auto",
                    options: Mapping[str, Any] | None = None, world: str | Path | None = None,
                    sequences: Any = None, depth_backend: Any = None):
    """A Segmenter by name (``SEGMENTERS``); ``none`` gives None. ``options`` go to its constructor.

    ``boxes`` reads given 2D detections: option ``boxes=PATH`` (a folder of KITTI label files, or a
    MOT ``det.txt`` with ``cls=...``), refined into masks with ``depth_backend``'s depth.
    """
    opts = dict(options or {})
    if name == "none":
        if opts:
            raise ValueError(f"segmenter 'none' takes no options, got {sorted(opts)}")
        return None
    if name == "grounded-sam":
        from plot_train.perception.grounded_sam import GroundedSam

        return GroundedSam.from_weights(weights, device=device, **opts)
    if name == "sim":
        return _build_sim("SimSegmenter", world, opts)
    if name == "boxes":
        return _build_boxes(opts, depth_backend)
    raise ValueError(f"unknown segmenter '{name}'; known: {list(SEGMENTERS)}")


def build_depth(name: str, *, weights: str | Path | None = None, device: str = "auto",
                options: Mapping[str, Any] | None = None, world: str | Path | None = None,
                sequences: Any = None):
    """A DepthEstimator by name (``DEPTHS``). ``lidar`` needs ``sequences`` (loaders' FrameSequences)."""
    opts = dict(options or {})
    if name == "hf-depth":
        from plot_train.perception.depth_models import HFDepth

        return HFDepth.from_weights(weights, device=device, **opts)
    if name == "unidepth":
        from plot_train.perception.depth_models import UniDepth

        return UniDepth.from_weights(weights, device=device, **opts)
    if name == "moge":
        from plot_train.perception.depth_models import MoGeDepth

        return MoGeDepth.from_weights(weights, device=device, **opts)
    if name == "lidar":
        cls = _lazy("plot_train.perception.lidar", "LidarDepth")()
        seqs = _need({"sequences": sequences}, "sequences", name,
                     "the loaded KITTI sequences with Velodyne scans and calibration")
        try:
            return cls.from_sequences(seqs, **opts)
        except TypeError as exc:
            raise ValueError(f"perception backend 'lidar': bad options {sorted(opts)}: {exc}") from exc
    if name == "sim":
        return _build_sim("SimDepth", world, opts)
    raise ValueError(f"unknown depth backend '{name}'; known: {list(DEPTHS)}")


def build_tracker(name: str, *, weights: str | Path | None = None, device: str = "auto",
                  options: Mapping[str, Any] | None = None, world: str | Path | None = None,
                  sequences: Any = None):
    """A PointTracker by name (``TRACKERS``). ``flow`` (OpenCV DIS) needs no weights."""
    opts = dict(options or {})
    if name == "flow":
        cls = _lazy("plot_train.perception.flow", "FlowTracker")()
        return _construct(cls, opts, name)
    if name == "cotracker":
        from plot_train.perception.point_trackers import CoTracker3

        return CoTracker3.from_weights(weights, device=device, **opts)
    if name == "alltracker":
        from plot_train.perception.point_trackers import AllTracker

        return AllTracker.from_weights(weights, device=device, **opts)
    if name == "sim":
        return _build_sim("SimTracker", world, opts)
    raise ValueError(f"unknown tracker '{name}'; known: {list(TRACKERS)}")


def build_perception(*, segmenter: str = "grounded-sam", depth: str = "hf-depth", tracker: str = "flow",
                     weights: str | Path | None = None, device: str = "auto",
                     segmenter_options: Mapping[str, Any] | None = None,
                     depth_options: Mapping[str, Any] | None = None,
                     tracker_options: Mapping[str, Any] | None = None,
                     world: str | Path | None = None, sequences: Any = None):
    """The Perception bundle PLOT runs, from backend names (see the module docstring).

    ``weights``: the local weights folder (layout above); ``device``: ``auto`` | ``cpu`` | ``cuda[:i]``;
    ``*_options``: keyword arguments of each backend's constructor (e.g. ``{"box_threshold": 0.3}``);
    ``world``: the synthetic world folder (``sim`` backends); ``sequences``: the loaded
    FrameSequences (``lidar`` depth). Backends are built in the order depth, segmenter, tracker
    (the ``boxes`` segmenter uses the depth), so the first unavailable one raises
    :class:`BackendUnavailable` before any model runs.
    """
    from plot_train.perception.protocols import Perception

    ctx = {"weights": weights, "device": device, "world": world, "sequences": sequences}
    dep = build_depth(depth, options=depth_options, **ctx)
    # the boxes segmenter refines its boxes with the depth backend, so depth is built first
    seg = build_segmenter(segmenter, options=segmenter_options, depth_backend=dep, **ctx)
    trk = build_tracker(tracker, options=tracker_options, **ctx)
    return Perception(segmenter=seg, depth=dep, tracker=trk)


def parse_options(items: list[str] | None, flag: str = "--option") -> dict[str, Any]:
    """``["box_threshold=0.35", "prompt=car. person."]`` -> dict; values parsed as YAML scalars
    (numbers, booleans, null), anything else kept as a string. For CLI ``KEY=VALUE`` flags."""
    import yaml

    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"{flag} {item!r}: expected KEY=VALUE")
        key, value = item.split("=", 1)
        key = key.strip().replace("-", "_")
        if not key:
            raise ValueError(f"{flag} {item!r}: empty key")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            parsed = value
        # only scalars are parsed; a value that YAML reads as a list or mapping stays text
        out[key] = parsed if parsed is None or isinstance(parsed, (str, int, float, bool)) else value
    return out


PERCEPTION_KEYS = ("segmenter", "depth", "tracker", "weights", "device", "segmenter_options", "depth_options",
                   "tracker_options")


def perception_settings(data: Mapping[str, Any] | None, source: str = "config") -> dict[str, Any]:
    """The ``perception:`` section of a label config (e.g. configs/kitti_plot.yaml) as keyword
    arguments of :func:`build_perception`; a whole config with that section is accepted too.

    Unknown keys, unknown backend names and non-mapping ``*_options`` raise ValueError naming the
    key and ``source``. Command-line flags override what this returns (the caller merges).
    """
    data = dict(data or {})
    if "perception" in data and isinstance(data["perception"], Mapping):
        data = dict(data["perception"])
    unknown = sorted(set(data) - set(PERCEPTION_KEYS))
    if unknown:
        raise ValueError(f"{source}: unknown perception key(s) {unknown}; known: {list(PERCEPTION_KEYS)}")
    for key, known in (("segmenter", SEGMENTERS), ("depth", DEPTHS), ("tracker", TRACKERS)):
        if key in data and data[key] not in known:
            raise ValueError(f"{source}: perception.{key} = {data[key]!r}; known: {list(known)}")
    for key in ("segmenter_options", "depth_options", "tracker_options"):
        if key in data:
            if data[key] is None:
                data[key] = {}
            if not isinstance(data[key], Mapping):
                raise ValueError(f"{source}: perception.{key} must be a mapping of option: value")
            data[key] = dict(data[key])
    return data


def fingerprint(path: str | Path) -> str:
    """A short, cheap identity of local weights for cache keys: two different checkpoints under
    the same folder name must not share cached labels. A file: sha1 of its size and first and
    last MiB; a folder: sha1 of every file's relative name and size plus its small JSON files."""
    import hashlib

    p = Path(path)
    h = hashlib.sha1()
    mib = 1 << 20

    def add_file(f: Path) -> None:
        size = f.stat().st_size
        h.update(f"{size}".encode())
        with open(f, "rb") as fh:
            h.update(fh.read(mib))
            if size > 2 * mib:
                fh.seek(-mib, 2)
                h.update(fh.read(mib))

    if p.is_file():
        add_file(p)
    elif p.is_dir():
        for f in sorted(q for q in p.rglob("*") if q.is_file()):
            rel = f.relative_to(p).as_posix()
            h.update(rel.encode())
            if f.suffix == ".json" and f.stat().st_size < mib:
                h.update(f.read_bytes())
            else:
                h.update(f"{f.stat().st_size}".encode())
    else:
        return "missing"
    return h.hexdigest()[:16]


# --------------------------------------------------------------------------- command-line glue
DEFAULT_BACKENDS = {"segmenter": "grounded-sam", "depth": "hf-depth", "tracker": "flow"}


def add_perception_arguments(parser) -> None:
    """Add ``--segmenter --depth --tracker --weights --device`` and the repeatable
    ``--segmenter-option / --depth-option / --tracker-option KEY=VALUE`` flags to an argparse
    parser (cheap: no heavy imports). Read them back with :func:`perception_kwargs`."""
    g = parser.add_argument_group("perception backends (plot_train/perception/registry.py)")
    g.add_argument("--segmenter", choices=SEGMENTERS, default=None,
                   help="2D instances; 'none' = camera motion and tracks only (default: set by the command; "
                        "plot-train label: --backend, the config's perception: section, else sim on a "
                        "synthetic world and boxes/none on real data)")
    g.add_argument("--depth", choices=DEPTHS, default=None,
                   help="metric depth (default: as for --segmenter; sim on a synthetic world, lidar on KITTI)")
    g.add_argument("--tracker", choices=TRACKERS, default=None,
                   help="point tracker (default: as for --segmenter; flow, which needs no weights, on real data)")
    g.add_argument("--weights", default=None, metavar="DIR",
                   help="local weights folder: DIR/grounding-dino/, DIR/sam/, DIR/depth/, DIR/unidepth/, "
                        "DIR/moge/model.pt, DIR/cotracker3.pth, DIR/alltracker.pth")
    g.add_argument("--device", default=None, help="auto (default) | cpu | cuda[:i]")
    for part in ("segmenter", "depth", "tracker"):
        g.add_argument(f"--{part}-option", action="append", default=[], metavar="KEY=VALUE",
                       help=f"a constructor option of the {part} backend (repeatable), e.g. "
                            + {"segmenter": "box_threshold=0.3", "depth": "max_depth=80",
                               "tracker": "repo=~/src/alltracker"}[part])


def perception_kwargs(args, config: Mapping[str, Any] | None = None, source: str = "config") -> dict[str, Any]:
    """Keyword arguments of :func:`build_perception` from parsed flags (see
    :func:`add_perception_arguments`) over a config's ``perception:`` section over the defaults
    (grounded-sam, hf-depth, flow). Options merge key by key, flags winning."""
    out: dict[str, Any] = {**DEFAULT_BACKENDS, "weights": None, "device": "auto"}
    cfg = perception_settings(config, source=source) if config else {}
    for key in ("segmenter", "depth", "tracker", "weights", "device"):
        if cfg.get(key) is not None:
            out[key] = cfg[key]
        if getattr(args, key, None) is not None:
            out[key] = getattr(args, key)
    for part in ("segmenter", "depth", "tracker"):
        flags = parse_options(getattr(args, f"{part}_option", None), flag=f"--{part}-option")
        # options of the config belong to the config's backend; a different backend on the command line drops them
        from_cfg = cfg.get(f"{part}_options", {}) if cfg.get(part, out[part]) == out[part] else {}
        out[f"{part}_options"] = {**from_cfg, **flags}
    return out
