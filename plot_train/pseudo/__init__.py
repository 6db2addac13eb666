"""The PLOT label source: PLOT labels made on the fly (or read from the label cache) for detector training."""

from __future__ import annotations


def build_label_source(cfg, data_root, split, pseudo=None):
    """See :func:`plot_train.pseudo.source.build_label_source` (imported lazily: it pulls in PLOT)."""
    from plot_train.pseudo.source import build_label_source as build

    return build(cfg, data_root, split, pseudo)
