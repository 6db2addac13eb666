"""Which perception backends ``plot-train label`` builds: flags over ``--backend`` over the config.

Precedence, per part (segmenter / depth / tracker), highest first:
    1. ``--segmenter / --depth / --tracker`` (and ``--boxes`` implies ``--segmenter boxes``);
    2. the ``--backend`` shorthand, when given;
    3. the config file's ``perception:`` section;
    4. the default shorthand: ``sim`` on a synthetic world, ``flow`` elsewhere.

Shorthands: ``sim`` = sim segmenter + sim depth + sim tracker (synthetic world only);
``flow`` = sim segmenter + sim depth + OpenCV flow tracker on a synthetic world, and on real data
``boxes`` (with ``--boxes``; ``none`` without) + ``lidar`` depth + ``flow`` tracker.

Options merge key by key: config ``*_options`` (only for the config's own backend name), then
``--preset`` / ``--seed`` (sim backends), ``--boxes*`` (boxes segmenter), then ``--*-option KEY=VALUE``.
Nothing here imports numpy or torch (the ``--help`` path stays cheap).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

PARTS = ("segmenter", "depth", "tracker")
SHORTHANDS = ("sim", "flow")
MONOCULAR_DEPTHS = ("hf-depth", "unidepth", "moge")
INTRINSICS_DEPTHS = ("unidepth", "moge")  # depth models that estimate K (depth_models.estimate_sequence_intrinsics)


def shorthand_backends(backend: str, *, synthetic: bool, has_boxes: bool) -> dict[str, str]:
    """The (segmenter, depth, tracker) names a ``--backend`` shorthand stands for (module docstring)."""
    if backend == "sim":
        return {"segmenter": "sim", "depth": "sim", "tracker": "sim"}
    if backend == "flow":
        if synthetic:
            return {"segmenter": "boxes" if has_boxes else "sim", "depth": "sim", "tracker": "flow"}
        return {"segmenter": "boxes" if has_boxes else "none", "depth": "lidar", "tracker": "flow"}
    raise SystemExit(f"plot-train label: --backend {backend!r}: expected one of {list(SHORTHANDS)}")


def find_world(args: argparse.Namespace) -> Path | None:
    """The synthetic world folder the sim backends read (world.json inside): --data, its parent, or
    the parent of --raw (a synthetic world's object layout labeled as real KITTI object); else None."""
    data = Path(args.data)
    cands = [data, data.parent]
    if getattr(args, "raw", None):
        cands.append(Path(args.raw).parent)
    return next((c for c in cands if (c / "world.json").is_file()), None)


def resolve_perception(args: argparse.Namespace, perception_section: dict | None, *, synthetic: bool,
                       layout: str, world: Path | None = None) -> dict[str, Any]:
    """Keyword arguments of ``registry.build_perception`` (without ``world`` / ``sequences``).

    Raises SystemExit with a message naming the flags for combinations that cannot run:
    video without a monocular depth model, sim backends off the synthetic world, the boxes
    segmenter without a boxes path.
    """
    from plot_train.perception.registry import perception_kwargs

    section = dict(perception_section or {})
    has_boxes = bool(getattr(args, "boxes", None))
    default = args.backend or ("sim" if synthetic else "flow")
    short = shorthand_backends(default, synthetic=synthetic, has_boxes=has_boxes)
    ns = argparse.Namespace(**vars(args))
    for part in PARTS:
        if getattr(args, part, None) is not None:
            continue
        if part == "segmenter" and has_boxes:
            ns.segmenter = "boxes"
        elif args.backend is not None or part not in section:
            setattr(ns, part, short[part])
    try:
        kw = perception_kwargs(ns, section, source=str(getattr(args, "config", None) or "config"))
    except ValueError as exc:
        raise SystemExit(f"plot-train label: {exc}") from None
    _check(kw, world=world if world is not None else (Path(args.data) if synthetic else None), layout=layout,
           has_boxes=has_boxes)
    for part in PARTS:
        if kw[part] == "sim":
            opts = {"preset": args.preset, "seed": args.seed}
            opts.update(kw[f"{part}_options"])
            kw[f"{part}_options"] = opts
    if kw["segmenter"] == "boxes":
        kw["segmenter_options"] = {**boxes_options(args), **kw["segmenter_options"]}
    return kw


def _check(kw: dict, *, world: Path | None, layout: str, has_boxes: bool) -> None:
    names = {p: kw[p] for p in PARTS}
    if layout == "video" and names["depth"] not in MONOCULAR_DEPTHS:
        raise SystemExit(f"plot-train label: video needs --depth {'|'.join(MONOCULAR_DEPTHS)} (no LiDAR; "
                         f"got --depth {names['depth']}, the default of real data when no depth is given)")
    if world is None:
        sims = [f"--{p} sim" for p, n in names.items() if n == "sim"]
        if sims:
            raise SystemExit(f"plot-train label: {', '.join(sims)} needs a synthetic world (--data with world.json); "
                             f"on real data use e.g. --segmenter boxes|grounded-sam --depth lidar|hf-depth "
                             f"--tracker flow (or --backend flow)")
    if names["segmenter"] == "boxes" and not has_boxes and "boxes" not in kw["segmenter_options"] \
            and "path" not in kw["segmenter_options"]:
        raise SystemExit("plot-train label: --segmenter boxes needs --boxes PATH (a folder of KITTI label_2 "
                         "files, or a MOT det.txt with --boxes-format mot --boxes-class CLASS)")


def boxes_options(args: argparse.Namespace) -> dict[str, Any]:
    """Options of the ``boxes`` segmenter from ``--boxes PATH [--boxes-format kitti|mot] [--boxes-class C]``.

    Format ``auto`` (default): a file is a MOT det.txt, a folder holds KITTI label_2 files. A MOT
    folder (``SEQ/det/det.txt`` as MOT17 ships it, or ``SEQ/det.txt``) is accepted with ``mot``.
    """
    path = getattr(args, "boxes", None)
    if not path:
        return {}
    p = Path(path).expanduser()
    fmt = getattr(args, "boxes_format", None) or "auto"
    if not p.exists():
        raise SystemExit(f"plot-train label: --boxes {p} does not exist")
    if fmt == "auto":
        fmt = "mot" if p.is_file() else "kitti"
    if fmt == "kitti":
        if not p.is_dir():
            raise SystemExit(f"plot-train label: --boxes {p}: --boxes-format kitti needs a folder of per-frame "
                             f"label_2 files (a single file is a MOT det.txt: --boxes-format mot)")
        if getattr(args, "boxes_class", None):
            raise SystemExit("plot-train label: --boxes-class applies to MOT detections (--boxes-format mot); "
                             "KITTI label files carry their own class")
        return {"boxes": str(p)}
    if p.is_dir():
        for cand in (p / "det" / "det.txt", p / "det.txt"):
            if cand.is_file():
                p = cand
                break
        else:
            raise SystemExit(f"plot-train label: --boxes {p}: no det.txt (or det/det.txt) inside for --boxes-format mot")
    return {"boxes": str(p), "cls": getattr(args, "boxes_class", None) or "Car"}
