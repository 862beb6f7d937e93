"""The calibration lcil writes agrees with the camera the simulator renders from."""

import numpy as np
import pytest

from lcil.scene.sampler import sample_scene
from lcil.sim.camera import top_camera
from lcil.sim.table_top import CameraConfig, TableTop


@pytest.mark.parametrize("size", [(240, 320), (64, 80)])
def test_the_calibration_projects_points_as_the_simulators_camera_does(size):
    height, width = size
    sim = TableTop(sample_scene(4), CameraConfig(height=height, width=width))
    try:
        cal = top_camera(height, width)
        assert np.allclose(cal.position, sim.data.cam_xpos[sim._cam_id])
        mujoco_axes = sim.data.cam_xmat[sim._cam_id].reshape(3, 3)
        assert np.allclose(cal.rotation, mujoco_axes @ np.diag([1.0, -1.0, -1.0]))
        assert np.allclose(cal.rotation.T @ cal.rotation, np.eye(3))  # a rotation
        points = np.random.default_rng(0).uniform([0.2, -0.4, 0.0], [0.8, 0.4, 0.2], size=(50, 3))
        assert np.allclose(cal.project(points), sim.project(points), atol=1e-6)
        # The frame is the robot's: the Panda's base sits at the world origin.
        base = sim.arm.mjcf_model.worldbody.body[0]
        assert np.allclose(sim.physics.bind(base).xpos, 0.0, atol=1e-9)
        k = np.array(cal.to_dict()["intrinsics"])
        assert k[0, 2] == width / 2 and k[1, 2] == height / 2 and k[0, 0] == pytest.approx(cal.focal)
    finally:
        sim.close()
