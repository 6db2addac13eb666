"""geometry: KITTI camera and box conventions, rotations, registration, PCA, IoU.

Modules (import what you need; nothing heavy is imported here):
    camera        project / back-project, depth map -> points, intrinsics under resize and crop
    boxes         KITTI box corners (order drawn there), alpha <-> ry, BEV, 2D boxes, horizontal flip
    rotations     yaw <-> matrix (the paper's Phi), SO(3) helpers
    registration  weighted Umeyama in SE(3) / Sim(3), RANSAC
    transforms    4x4 transforms (a_to_b) on points and box7 rows, inverse
    pca           PCA yaw of bird's-eye-view points, robust percentile extents
    iou           2D / BEV / 3D IoU (numpy and torch)
"""
