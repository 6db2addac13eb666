"""KITTI split files: ``ImageSets/<split>.txt``, one frame id per line."""

from __future__ import annotations

from pathlib import Path


def read_split(root: str | Path, split: str) -> list[str]:
    """Frame ids of ``split`` from ``root/ImageSets/<split>.txt`` or ``root/../ImageSets/<split>.txt``.

    ``root`` is a KITTI object folder (``.../training`` holding ``image_2``); split ``all`` without a
    split file means every image in ``root/image_2``.
    """
    root = Path(root)
    for cand in (root / "ImageSets" / f"{split}.txt", root.parent / "ImageSets" / f"{split}.txt"):
        if cand.is_file():
            ids = [ln.strip() for ln in cand.read_text().splitlines() if ln.strip()]
            if not ids:
                raise ValueError(f"{cand}: split file is empty")
            return ids
    if split == "all":
        ids = sorted(p.stem for p in (root / "image_2").glob("*.png"))
        if not ids:
            raise FileNotFoundError(f"{root / 'image_2'}: no .png images")
        return ids
    raise FileNotFoundError(f"no split file {split}.txt in {root / 'ImageSets'} or {root.parent / 'ImageSets'} "
                            "(use split 'all' for every image)")
