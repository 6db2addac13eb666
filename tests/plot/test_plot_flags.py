"""Motion states and box flags: str-valued Enums that write the strings the sidecars always held."""

import json

from plot_train.plot.flags import BoxFlag, MotionState


def test_flag_helpers():
    assert BoxFlag.RECOVERED == "recovered" and len({BoxFlag.RECOVERED, "recovered"}) == 1
    assert json.dumps([BoxFlag.SIZE_PRIOR, MotionState.STATIC]) == '["size_prior", "static"]'
    assert BoxFlag.uses_size_prior(["few_points", "size_prior_axis"])  # plain strings, as read from a sidecar
    assert BoxFlag.uses_size_prior([BoxFlag.SIZE_PRIOR])
    assert not BoxFlag.uses_size_prior(["few_points", "recovered", BoxFlag.mask("size_prior")])
    assert BoxFlag.mask("depth_mode") == "mask:depth_mode"
    assert BoxFlag.mask_source("mask:depth_mode") == "depth_mode" and BoxFlag.mask_source("recovered") is None
    assert MotionState.of(True) is MotionState.MOVING and MotionState.of(False) is MotionState.STATIC


def test_selftrain_refines_the_size_of_prior_sized_boxes_only():
    """The self-training merge takes a confident prediction's size for a box whose size is the prior's
    (``size_prior`` or ``size_prior_axis``, read back as plain strings) and for no other box."""
    import numpy as np

    from plot_train.data.kitti.objects import KittiObject
    from plot_train.train.selftrain import MergeRule, MergeStats, merge_window

    def car(dims, score):
        return KittiObject("Car", dims=np.array(dims), location=np.array([1.0, 1.6, 12.0]), ry=0.0, score=score)

    pred = car([1.5, 1.7, 4.2], 0.9)
    for flags, refined in ((["size_prior_axis"], True), (["size_prior"], True), (["few_points", "mask:size_prior"], False)):
        stats = MergeStats()
        out = merge_window({"000000": ([car([1.5, 1.6, 1.0], 0.8)], [flags], [pred], np.eye(4))}, MergeRule(), stats)
        assert np.allclose(out["000000"][0].dims, pred.dims if refined else [1.5, 1.6, 1.0]), flags
        assert stats.refined == int(refined)
