"""The sidecar of a label file: track ids and provenance, as JSON next to the ``label_2`` file.

``000012.txt`` gets ``000012.json`` in the same folder, so that other KITTI tools see only the
standard 15/16-column labels. The content is a JSON object chosen by the writer; the project's
writers use these keys (readers must tolerate missing ones and ignore unknown ones):
    ``"version"``: int, the schema version (1).
    ``"track_ids"``: list of int, one per label line in file order (-1 = no track).
    ``"provenance"``: object, e.g. ``{"source": "plot", "config_hash": ..., "window": ...}``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from plot_train.data.atomic import atomic_write_json
from plot_train.data.kitti._parse import KittiFormatError

SIDECAR_VERSION = 1


def sidecar_path(label_path: str | os.PathLike) -> Path:
    """The sidecar's path for a label file: same folder and stem, suffix ``.json``."""
    return Path(label_path).with_suffix(".json")


def write_sidecar(label_path: str | os.PathLike, data: dict[str, Any]) -> Path:
    """Write ``data`` (a JSON-serialisable dict; numpy values are converted) as the label file's
    sidecar, atomically. Adds ``"version"`` when absent. Returns the sidecar path."""
    if not isinstance(data, dict):
        raise TypeError(f"sidecar data for {os.fspath(label_path)}: expected a dict, got {type(data).__name__}")
    payload = {"version": SIDECAR_VERSION, **data}
    return atomic_write_json(sidecar_path(label_path), payload)


def read_sidecar(label_path: str | os.PathLike) -> dict[str, Any] | None:
    """The sidecar of ``label_path`` as a dict, or None when there is none.

    Raises :class:`KittiFormatError` naming the sidecar file (and line) when it is not a JSON object.
    """
    path = sidecar_path(label_path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise KittiFormatError(f"{path} line {exc.lineno}: not valid JSON ({exc.msg})") from None
    if not isinstance(data, dict):
        raise KittiFormatError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data
