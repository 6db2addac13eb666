"""The synthetic driving world: exact ground truth for the demo, the tests and the ablations.

Modules (one job each):
    config      WorldConfig: every knob, validated and serialisable
    world       procedural road, ego path and agents from a seed (world-frame conventions)
    replay      real KITTI tracking traffic placed in the world
    shapes      object meshes (car, pedestrian, cyclist) spanning exactly their KITTI boxes
    scenery     the static mesh: road, markings, kerbs, sidewalks, facades, poles, trees
    textures    periodic procedural textures fixed to surfaces
    render      Open3D ray casting: RGB, metric depth (z), instance ids
    annotate    KITTI labels: truncation, occlusion, 2D boxes, DontCare
    writer      raw / tracking and KITTI object layouts on disk
    loader      reading a world folder back with ground-truth access
    figure      the picture of a frame (image, depth, instances, BEV)
    command     ``plot-train synth``
"""
