"""Shared fixtures of the labeler tests: small ray-cast worlds (416 x 128 px, 12 frames)."""

import warnings

import pytest

from tests.plot.plot_fakeworld import CAR, FakeObject, FakeWorld, default_scene


@pytest.fixture(scope="session")
def scene():
    """The default scene: parked cars, a car ahead, an oncoming car, a pedestrian; camera at 1 m/frame."""
    return default_scene(T=12)


@pytest.fixture(scope="session")
def turning_scene():
    """The same objects with the camera turning 1.5 deg per frame."""
    return default_scene(T=12, turn=0.026)


@pytest.fixture(scope="session")
def static_camera_scene():
    """A parked camera watching one parked and one crossing car."""
    objs = [FakeObject("Car", CAR, (-3.0, 15.0), ry=-1.57),
            FakeObject("Car", CAR, (-6.0, 22.0), velocity=(0.8, 0.0), ry=0.0)]
    return FakeWorld(objs, T=10, speed=0.0)


@pytest.fixture(scope="session")
def world(tmp_path_factory):
    """A 1-sequence, 12-frame world written by ``plot-train synth`` (the command tests label it; a test
    module may define its own ``world``)."""
    out = tmp_path_factory.mktemp("world")
    from plot_train.cli import main

    assert main(["synth", "--out", str(out), "--sequences", "1", "--frames", "12", "--seed", "5",
                 "--resolution", "416", "128", "--objects", "6", "--threads", "1", "--scene", "classic"]) == 0
    return out


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        yield
