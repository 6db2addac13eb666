"""Where a perception backend's weights are, and the one error a backend raises when it cannot run.

Every real model reads its weights from one local folder (``--weights DIR``); each backend class
declares its files inside it as :class:`WeightSpec` (see :mod:`plot_train.perception.registry`,
whose ``describe_backends()`` and ``plot-train label --list-backends`` print the whole layout). A
missing package or weight file raises :class:`BackendUnavailable` once, naming what to
``pip install`` or where the file goes; nothing falls back to another model. Nothing heavy is
imported here: torch only inside :func:`resolve_device`.
"""

from __future__ import annotations

import hashlib
import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from plot_train.perception.registry import BuildContext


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


@dataclass(frozen=True)
class WeightSpec:
    """One weight file or folder of a backend, relative to ``--weights DIR``.

    ``sub_path``: e.g. ``"depth"`` (a folder) or ``"moge/model.pt"`` (a file: its last part has a
    dot); ``what``: one line saying what goes there (which checkpoint, in which format);
    ``option``: the backend option that points elsewhere instead (``path=...``);
    ``must_contain``: a file a folder must hold (``config.json`` of a Hugging Face folder), or None.
    """

    sub_path: str
    what: str
    option: str = "path"
    must_contain: str | None = None

    @property
    def is_folder(self) -> bool:
        return "." not in Path(self.sub_path).name

    def shown(self) -> str:
        """``DIR/sub_path`` as the layout writes it (folders end in ``/``)."""
        return f"DIR/{self.sub_path}{'/' if self.is_folder else ''}"

    def locate(self, weights: str | Path | None, path: str | Path | None = None, *, backend: str) -> Path:
        """``path`` if given, else ``weights / sub_path``. Raises BackendUnavailable naming the expected
        location when it does not exist (or, for a folder, lacks ``must_contain``)."""
        if path is not None:
            p = Path(path).expanduser()
            where = f"option {self.option}={p}"
        elif weights is not None:
            p = Path(weights).expanduser() / self.sub_path
            where = f"--weights {Path(weights).expanduser()} (expected {self.sub_path} inside it)"
        else:
            raise BackendUnavailable(
                f"perception backend '{backend}' needs local weights: pass --weights DIR with DIR/{self.sub_path} "
                f"(plot-train label --list-backends shows the layout), or the option {self.option}=..."
            )
        if not p.exists():
            raise BackendUnavailable(
                f"perception backend '{backend}': weights not found at {p} (from {where}). Put the "
                f"{'folder' if self.is_folder else 'file'} there; layout: DIR/{self.sub_path}"
            )
        if self.must_contain is not None and p.is_dir() and not (p / self.must_contain).exists():
            raise BackendUnavailable(
                f"perception backend '{backend}': {p} has no {self.must_contain}; it must be a model folder "
                f"as written by save_pretrained (layout: DIR/{self.sub_path}/{self.must_contain})"
            )
        return p


class FromWeights:
    """Base of a backend built by its ``from_weights(weights, *, device, **options)`` classmethod:
    gives it the registry's ``build``."""

    @classmethod
    def build(cls, options: dict, context: BuildContext) -> Any:
        return cls.from_weights(context.weights, device=context.device, **options)


def resolve_device(device: str | None) -> str:
    """``auto`` / None -> ``cuda`` when torch sees a GPU, else ``cpu``; anything else unchanged."""
    if device in (None, "auto"):
        import torch

        return "cuda" if torch.cuda.is_available() else "cpu"
    return str(device)


def fingerprint(path: str | Path) -> str:
    """A short, cheap identity of local weights for cache keys: two different checkpoints under
    the same folder name must not share cached labels. A file: sha1 of its size and first and
    last MiB; a folder: sha1 of every file's relative name and size plus its small JSON files."""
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
