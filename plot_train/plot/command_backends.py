"""Which perception backends ``plot-train label`` builds: flags over ``--backend`` over the config.

Precedence, per part (segmenter / depth / tracker), highest first:
    1. ``--segmenter / --depth / --tracker`` (and ``--boxes`` implies ``--segmenter boxes``);
    2. the ``--backend`` shorthand, when given;
    3. the config file's ``perception:`` section;
    4. the default perception (``registry.default_backends``): the ``sim`` shorthand on a
       synthetic world, ``flow`` elsewhere.

Shorthands (``registry.shorthand_backends``): ``sim`` = sim segmenter + sim depth + sim tracker
(synthetic world only); ``flow`` = sim segmenter + sim depth + OpenCV flow tracker on a synthetic
world, and on real data ``boxes`` (with ``--boxes``; ``none`` without) + ``lidar`` depth + ``flow`` tracker.

Options merge key by key: config ``*_options`` (only for the config's own backend name), then
``--preset`` / ``--seed`` (sim backends), ``--boxes*`` (the segmenter that needs boxes), then
``--*-option KEY=VALUE``. What a backend needs (a monocular depth for video, the synthetic world,
given boxes) is its registry declaration. Nothing here imports numpy or torch itself.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from plot_train.perception.arguments import perception_kwargs
from plot_train.perception.registry import (
    DEPTHS,
    PARTS,
    REGISTRIES,
    SEGMENTERS,
    default_backends,
    shorthand_backends,
)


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
    section = dict(perception_section or {})
    has_boxes = bool(getattr(args, "boxes", None))
    if args.backend is not None:
        short = shorthand_backends(args.backend, synthetic=synthetic, has_boxes=has_boxes)
    else:
        short = default_backends(synthetic=synthetic, has_boxes=has_boxes)
    ns = argparse.Namespace(**vars(args))
    for part in PARTS:
        if getattr(args, part, None) is not None:
            continue
        if part == "segmenter" and has_boxes:
            ns.segmenter = "boxes"
        elif args.backend is not None:  # a shorthand on the command line beats the config
            setattr(ns, part, short[part])
    try:
        kw = perception_kwargs(ns, section, source=str(getattr(args, "config", None) or "config"), defaults=short)
    except ValueError as exc:
        raise SystemExit(f"plot-train label: {exc}") from None
    _check(kw, world=world if world is not None else (Path(args.data) if synthetic else None), layout=layout,
           has_boxes=has_boxes)
    for part in PARTS:
        if kw[part] == "sim":
            opts = {"preset": args.preset, "seed": args.seed}
            opts.update(kw[f"{part}_options"])
            kw[f"{part}_options"] = opts
    if "boxes" in SEGMENTERS.get(kw["segmenter"]).needs:
        kw["segmenter_options"] = {**boxes_options(args), **kw["segmenter_options"]}
    return kw


def _check(kw: dict, *, world: Path | None, layout: str, has_boxes: bool) -> None:
    names = {p: kw[p] for p in PARTS}
    if layout == "video" and not DEPTHS.get(names["depth"]).monocular:
        monocular = "|".join(k for k in DEPTHS if DEPTHS.get(k).monocular)
        raise SystemExit(f"plot-train label: video needs --depth {monocular} (no LiDAR; "
                         f"got --depth {names['depth']}, the default of real data when no depth is given)")
    if world is None:
        sims = [f"--{p} {n}" for p, n in names.items() if "world" in REGISTRIES[p].get(n).needs]
        if sims:
            raise SystemExit(f"plot-train label: {', '.join(sims)} needs a synthetic world (--data with world.json); "
                             f"on real data use e.g. --segmenter boxes|grounded-sam --depth lidar|hf-depth "
                             f"--tracker flow (or --backend flow)")
    given = has_boxes or "boxes" in kw["segmenter_options"] or "path" in kw["segmenter_options"]
    if "boxes" in SEGMENTERS.get(names["segmenter"]).needs and not given:
        raise SystemExit(f"plot-train label: --segmenter {names['segmenter']} needs --boxes PATH (a folder of "
                         "KITTI label_2 files, or a MOT det.txt with --boxes-format mot --boxes-class CLASS)")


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
