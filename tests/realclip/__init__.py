"""Tests on the real KITTI samples in ../shared/data (marked realdata; they skip where it is absent)."""
