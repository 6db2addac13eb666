"""data/kitti"""
