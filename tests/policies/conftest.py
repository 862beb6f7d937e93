"""A tiny real dataset recorded once for the policy tests."""

import pytest

from lcil.sim.scene import CameraConfig
from recorders.record import RecordRequest, record
from recorders.rollout import RecordSettings


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("policy-data") / "lcil" / "tiny"
    settings = RecordSettings(camera=CameraConfig(height=48, width=64))
    record(RecordRequest(out=root, episodes=12, seed=0, workers=1, settings=settings, progress=False))
    return root
