"""The label cache shared by DataLoader workers, DDP ranks and labeling workers (and by every run on
the same data); :class:`plot_train.plot.label_store.LabelCacheStore` writes windows into it.

One entry per labeled window, named by a content key (see :func:`cache_key`): the window's
identity, the labeler configuration and the perception backends' identities. A changed config or
backend gives a new key, so it relabels; an unchanged one finds its entry and never does.

Safety:
- entries are written atomically (temp file + ``os.replace``), so a reader sees either nothing or
  a whole entry;
- each entry carries the SHA-256 of its body; an entry that fails to parse or to verify (a torn
  copy, a truncated disk write) is treated as missing, removed and recomputed;
- :meth:`LabelCache.get_or_compute` holds an exclusive POSIX lock (``fcntl.lockf``, which also
  works on NFS) on a per-key lock file while it computes, so two processes never label the same
  window at once: the second waits, then reads the first one's entry.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import logging
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plot_train.data.atomic import atomic_write_text, json_default

log = logging.getLogger(__name__)

CACHE_FORMAT = 1


def canonical_json(obj: Any) -> str:
    """JSON with sorted keys and no whitespace, so equal content gives equal text."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=json_default)


def cache_key(window: dict, config: dict, backends: dict) -> str:
    """SHA-256 (hex) of the window identity, the labeler config and the backends' identities.

    ``window`` names the frames (e.g. ``{"dataset": ..., "sequence": "0003", "frames": [40, ..., 59]}``);
    ``config`` is the labeler configuration as a plain dict; ``backends`` the
    :meth:`Perception.identity` dict. Any change in any of them changes the key.
    """
    text = canonical_json({"format": CACHE_FORMAT, "window": window, "config": config, "backends": backends})
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


@dataclass
class CacheStats:
    """Counts of what one process did with the cache."""

    hits: int = 0
    misses: int = 0
    torn: int = 0
    waited: int = 0


class LabelCache:
    """A folder of labeled-window entries, keyed by :func:`cache_key`.

    Layout: ``ROOT/<key[:2]>/<key>.json`` (entries) and ``ROOT/locks/<key>.lock``.
    """

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        (self.root / "locks").mkdir(exist_ok=True)
        self.stats = CacheStats()

    def path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.json"

    def load(self, key: str) -> dict | None:
        """The entry's payload, or None when missing or torn (a torn entry is removed)."""
        path = self.path(key)
        try:
            fh = open(path, "rb")
        except FileNotFoundError:
            return None
        with fh:  # held open until the unlink check below, so its inode cannot be reused meanwhile
            try:
                entry = json.loads(fh.read().decode("utf-8"))
                body = entry["body"]
                digest = hashlib.sha256(canonical_json(body).encode("utf-8")).hexdigest()
                if entry.get("sha256") != digest or entry.get("key") != key:
                    raise ValueError("checksum or key mismatch")
            except (ValueError, KeyError, TypeError) as exc:
                log.warning("label cache: torn entry %s (%s); it will be recomputed", path, exc)
                self.stats.torn += 1
                try:
                    # only the copy we read: another process may have replaced it with a whole entry since
                    if os.stat(path).st_ino == os.fstat(fh.fileno()).st_ino:
                        path.unlink()
                except FileNotFoundError:
                    pass
                return None
        return body

    def store(self, key: str, body: dict) -> Path:
        """Write ``body`` (JSON-serialisable) as the entry of ``key``, atomically."""
        digest = hashlib.sha256(canonical_json(body).encode("utf-8")).hexdigest()
        text = canonical_json({"format": CACHE_FORMAT, "key": key, "sha256": digest, "body": body})
        return atomic_write_text(self.path(key), text)

    def contains(self, key: str) -> bool:
        return self.load(key) is not None

    @contextmanager
    def lock(self, key: str) -> Iterator[None]:
        """Exclusive inter-process lock on one key (blocks until it is free)."""
        lock_path = self.root / "locks" / f"{key}.lock"
        with open(lock_path, "a+") as fh:
            fcntl.lockf(fh.fileno(), fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.lockf(fh.fileno(), fcntl.LOCK_UN)

    def get_or_compute(self, key: str, compute: Callable[[], dict]) -> tuple[dict, bool]:
        """The entry of ``key``; computed (under the key's lock) and stored when missing.

        Returns ``(body, hit)`` where ``hit`` says whether it came from the cache.
        """
        body = self.load(key)
        if body is not None:
            self.stats.hits += 1
            return body, True
        with self.lock(key):
            # Another process may have finished this window while we waited for the lock.
            body = self.load(key)
            if body is not None:
                self.stats.waited += 1
                self.stats.hits += 1
                return body, True
            body = compute()
            self.store(key, body)
            self.stats.misses += 1
            return body, False
