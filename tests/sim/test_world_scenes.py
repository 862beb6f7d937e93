"""Varied worlds in the simulator: each axis changes what it names and nothing else, the
camera's calibration follows its jitter, every object stays in view, the expert still works."""

import numpy as np
import pytest

from lcil.demos.rollout import DemoSettings, record_command
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import CAMERA_BOUNDS, LOOK_AXES, CameraJitter, WorldConfig
from lcil.sim.camera import scene_camera, top_camera
from lcil.sim.entities import TableArena
from lcil.sim.table_top import CameraConfig, TableTop
from lcil.sim.world import apply_world

SMALL = CameraConfig(96, 128)


def varied(axis=None) -> SceneConfig:
    return SceneConfig(world=WorldConfig.preset("varied", axis))


def test_the_thesis_world_leaves_the_arena_exactly_as_its_file_defines_it():
    arena, untouched = TableArena(), TableArena()
    apply_world(arena, None)
    assert arena.mjcf_model.to_xml_string() == untouched.mjcf_model.to_xml_string()


def _model_parts(sim: TableTop) -> dict:
    m = sim.model
    return {
        "lighting": (m.light_dir.copy(), m.light_diffuse.copy(), m.vis.headlight.ambient.copy()),
        "table": (m.tex_data.copy() if m.ntex else None,),
        "camera": (m.cam_pos.copy(), m.cam_quat.copy()),
        "clutter": (m.ngeom,),
    }


@pytest.mark.parametrize("axis", LOOK_AXES)
def test_each_axis_changes_its_own_part_of_the_model_and_the_image(axis):
    seed = 2
    plain, dressed = TableTop(sample_scene(seed, split="eval"), SMALL), TableTop(sample_scene(seed, varied(axis), "eval"), SMALL)
    try:
        a, b = _model_parts(plain), _model_parts(dressed)
        for part in a:
            same = all(np.array_equal(x, y) for x, y in zip(a[part], b[part]))
            assert same == (part != axis), part
        assert np.abs(plain.render().astype(int) - dressed.render()).mean() > 1.0
        # the objects' poses are the thesis world's
        for i in range(len(plain.scene.objects)):
            assert np.allclose(plain.object_state(i).position, dressed.object_state(i).position, atol=1e-4)
    finally:
        plain.close()
        dressed.close()


@pytest.mark.parametrize("seed", [0, 5, 11])
def test_the_calibration_is_the_moved_cameras(seed):
    scene = sample_scene(seed, varied("camera"), "eval")
    sim = TableTop(scene, SMALL)
    try:
        cal = sim.calibration()
        assert np.allclose(cal.position, sim.data.cam_xpos[sim._cam_id], atol=1e-9)
        assert np.allclose(cal.rotation, sim.data.cam_xmat[sim._cam_id].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0]), atol=1e-9)
        points = np.random.default_rng(seed).uniform([0.25, -0.4, 0.0], [0.75, 0.4, 0.1], size=(40, 3))
        assert np.allclose(cal.project(points), sim.project(points), atol=1e-6)
        # pixels back to the table: the inverse of the projection
        flat = points.copy()
        flat[:, 2] = 0.0
        assert np.allclose(cal.to_table(cal.project(flat)), flat, atol=1e-9)
        nominal = top_camera(SMALL.height, SMALL.width)
        assert not np.allclose(nominal.project(points), cal.project(points), atol=0.5)  # it did move
    finally:
        sim.close()


def test_every_object_stays_in_view_of_the_moved_camera():
    from lcil.scene.world import workspace_in_view

    for seed in range(60):
        scene = sample_scene(seed, varied("camera"), "eval")
        assert workspace_in_view(scene.world.camera)
        cal = scene_camera(240, 320, scene.world)
        outlines = np.concatenate([
            o.shape.outline() @ np.array([[np.cos(o.yaw), -np.sin(o.yaw), 0], [np.sin(o.yaw), np.cos(o.yaw), 0], [0, 0, 1]]).T
            + [o.x, o.y, 0.0]
            for o in scene.objects
        ])
        uv = cal.project(outlines)
        assert uv.min() >= 0 and (uv[:, 0] <= 320).all() and (uv[:, 1] <= 240).all(), seed
    # the check itself: the view's bounds at once lose the edge
    assert not workspace_in_view(CameraJitter(dz=-CAMERA_BOUNDS["dz"], roll_deg=CAMERA_BOUNDS["roll_deg"],
                                              dy=CAMERA_BOUNDS["dy"], yaw_deg=CAMERA_BOUNDS["yaw_deg"]))


@pytest.mark.parametrize("axis", ["clutter", "all"])
def test_the_expert_completes_commands_in_a_varied_world(axis):
    settings = DemoSettings(scene=varied(axis), camera=SMALL, split="eval")
    episodes = [e for seed in (1, 4) for e in record_command(seed, settings, images=axis == "all").episodes]
    assert episodes and all(e.success for e in episodes), [e.failure for e in episodes if not e.success]


def test_the_segmentation_labels_every_pixel_of_every_object_and_distractor():
    scene = sample_scene(0, varied("clutter"), "eval")
    sim = TableTop(scene, CameraConfig(240, 320))
    try:
        image = sim.render()
        labels = sim.segmentation()
        assert np.array_equal(sim.render(), image)  # segmenting leaves the colour rendering alone
        assert labels.shape == (240, 320)
        assert set(np.unique(labels)) == {-1, *range(len(scene.objects)), *(-2 - k for k in range(len(scene.world.clutter)))}
        for i, state in sim.free_objects():
            ys, xs = np.nonzero(labels == i)
            box = np.array([xs.min() / 320, ys.min() / 240, (xs.max() + 1) / 320, (ys.max() + 1) / 240])
            assert np.abs(box - state.bbox).max() <= 1.5 / 240, (i, box, state.bbox)  # the projected outline's box
    finally:
        sim.close()
