"""Shared parsing helpers for the KITTI text formats: errors that name file, line and field."""

from __future__ import annotations

import math
import os


class KittiFormatError(ValueError):
    """A KITTI text file that does not parse. The message names the file, the line and the field,
    e.g. ``label_2/000012.txt line 3: field 'ry' = 'abc' is not a number``."""


def where(path: str | os.PathLike, line_no: int | None = None) -> str:
    """``path`` or ``path line N`` for error messages (line numbers start at 1)."""
    return f"{os.fspath(path)}" if line_no is None else f"{os.fspath(path)} line {line_no}"


def parse_float(token: str, path, line_no: int, field: str) -> float:
    """A finite float, or a :class:`KittiFormatError` naming file, line and field."""
    try:
        value = float(token)
    except ValueError:
        raise KittiFormatError(f"{where(path, line_no)}: field '{field}' = '{token}' is not a number") from None
    if not math.isfinite(value):
        raise KittiFormatError(f"{where(path, line_no)}: field '{field}' = '{token}' is not finite")
    return value


def parse_int(token: str, path, line_no: int, field: str) -> int:
    """An integer (``3`` or an integral float such as ``3.00``), or a :class:`KittiFormatError`."""
    try:
        return int(token)
    except ValueError:
        pass
    value = parse_float(token, path, line_no, field)
    if value != int(value):
        raise KittiFormatError(f"{where(path, line_no)}: field '{field}' = '{token}' is not an integer")
    return int(value)


def read_lines(path) -> list[str]:
    """The file's lines without line endings; a missing file raises FileNotFoundError naming it."""
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read().splitlines()
    except FileNotFoundError:
        raise FileNotFoundError(f"{os.fspath(path)}: no such file") from None
    except UnicodeDecodeError as exc:
        raise KittiFormatError(f"{os.fspath(path)}: not UTF-8 text ({exc})") from None
