"""Command-line overrides of a training config, shared by ``train``, ``predict``, ``selftrain`` and
``standalone``: one table of flags, one function that adds them to a parser, one that applies them.

A flag left out (None) keeps the config's value. Adding an override is one row of ``OVERRIDES``.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Any


def batch_limit(text: str) -> int | float:
    """``--limit-train-batches``: a whole number is a count of batches, a fraction a share of the epoch."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a batch count or a fraction, got {text!r}") from None
    if text.strip().isdigit():
        return int(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a batch count (e.g. 2) or a fraction in [0, 1], got {text}")
    return value


def on_off(text: str) -> bool:
    """A switch's value: on / true / 1 or off / false / 0."""
    value = text.strip().lower()
    if value in ("on", "true", "1", "yes"):
        return True
    if value in ("off", "false", "0", "no"):
        return False
    raise argparse.ArgumentTypeError(f"expected on or off, got {text!r}")


@dataclass(frozen=True)
class Override:
    """``flag`` sets ``section.field`` of the config (``section`` None: a top-level field)."""

    flag: str
    section: str | None
    field: str
    type: Any
    help: str

    @property
    def dest(self) -> str:
        return self.flag.lstrip("-").replace("-", "_")


OVERRIDES: tuple[Override, ...] = (
    Override("--data", "data", "root", str, "KITTI object folder (image_2, calib, label_2); overrides data.root"),
    Override("--train-split", "data", "train_split", str, "training split name (data.train_split)"),
    Override("--val-split", "data", "val_split", str, "validation split name (data.val_split)"),
    Override("--batch-size", "data", "batch_size", int, "images per batch (data.batch_size)"),
    Override("--num-workers", "data", "num_workers", int, "DataLoader workers (data.num_workers)"),
    Override("--max-epochs", "trainer", "max_epochs", int, "training epochs (trainer.max_epochs)"),
    Override("--accelerator", "trainer", "accelerator", str, "Trainer accelerator (cpu, gpu, auto)"),
    Override("--devices", "trainer", "devices", str, "Trainer devices (e.g. 1, 4, auto)"),
    Override("--num-nodes", "trainer", "num_nodes", int, "Trainer nodes"),
    Override("--strategy", "trainer", "strategy", str, "Trainer strategy (auto, ddp, ...)"),
    Override("--precision", "trainer", "precision", str, "Trainer precision (32-true, 16-mixed, bf16-mixed)"),
    Override("--seed", None, "seed", int, "seed of every random draw (seed)"),
    Override("--channels-last", "speed", "channels_last", on_off, "on|off: NHWC backbone (speed.channels_last)"),
    Override("--fused-optimizer", "speed", "fused_optimizer", on_off, "on|off: fused AdamW (speed.fused_optimizer)"),
)


def add_override_arguments(parser: argparse.ArgumentParser, *, flags: Collection[str] | None = None,
                           required: Collection[str] = (), defaults: Mapping[str, Any] | None = None,
                           helps: Mapping[str, str] | None = None) -> None:
    """Add the override flags (``flags``: a subset of ``OVERRIDES``' flags; None = all) to ``parser``.

    ``required``: flags the command cannot do without; ``defaults``: flag -> value used when the
    flag is not given (instead of the config's); ``helps``: flag -> help text of this command.
    """
    known = {o.flag for o in OVERRIDES}
    for name in (*(flags or ()), *required, *(defaults or {}), *(helps or {})):
        if name not in known:
            raise ValueError(f"{name} is not an override flag (known: {', '.join(sorted(known))})")
    for o in OVERRIDES:
        if flags is not None and o.flag not in flags:
            continue
        default = (defaults or {}).get(o.flag)
        help_text = (helps or {}).get(o.flag, o.help)
        if default is not None:
            help_text += f" (default {default})"
        parser.add_argument(o.flag, dest=o.dest, type=o.type, default=default, required=o.flag in required,
                            help=help_text)


def apply_overrides(cfg, args: argparse.Namespace):
    """``cfg`` with every override flag of ``args`` that is set (not None) applied; flags a command
    did not add are simply absent from ``args``."""
    from plot_train.train.config import replace

    by_section: dict[str | None, dict[str, Any]] = {}
    for o in OVERRIDES:
        value = getattr(args, o.dest, None)
        if value is not None:
            by_section.setdefault(o.section, {})[o.field] = value
    for section, changes in by_section.items():
        cfg = dataclasses.replace(cfg, **changes) if section is None else replace(cfg, section, **changes)
    return cfg


def positive_int(text: str) -> int:
    """A whole number >= 1 (``--seeds``)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {value}")
    return value


def add_seed_arguments(parser: argparse.ArgumentParser) -> None:
    """``--seeds N`` and ``--json OUT`` of the commands that compare raw labels with trained detectors."""
    parser.add_argument("--seeds", type=positive_int, default=1,
                        help="train N detectors on the same labels, seeds SEED..SEED+N-1 (initialisation, data "
                             "order, augmentation); the table shows mean +- sample std; finished seeds are kept "
                             "on disk and not trained again")
    parser.add_argument("--json", default=None, metavar="OUT",
                        help="also write the numbers here: {raw, trained: {mean, std, per_seed}, rounds: [...]}")
