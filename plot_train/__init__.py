"""plot-train: PLOT pseudo-labels from monocular video, and a MonoDETR-style detector trained on them."""

__version__ = "0.1.0"
