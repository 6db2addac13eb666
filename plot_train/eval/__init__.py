"""Evaluation: KITTI AP (kitti_ap, kitti_match; the typed result in ap_result), label accuracy (label_accuracy), tracking
consistency (tracking), markdown tables (report) and the ``plot-train evaluate`` command (command).

Imports only :mod:`plot_train.geometry` and :mod:`plot_train.data` (KITTI readers, atomic writes).
"""
