"""An object's top face from its outline (lcil.perception.footprint): the size class and a
block's yaw, measured through the camera's calibration on the simulator's own masks."""

import math

import numpy as np
import pytest

from lcil.perception.footprint import size_class, top_face, top_height
from lcil.scene.objects import SHAPES, ObjectSpec, SceneSpec
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import WorldConfig
from lcil.sim.table_top import CameraConfig, TableTop

CAMERA = CameraConfig(240, 320)


def _faces(scene):
    sim = TableTop(scene, CAMERA)
    try:
        seg, camera = sim.segmentation(), sim.calibration()
        out = []
        for i, o in enumerate(scene.objects):
            rows, cols = np.nonzero(seg == i)
            state = sim.object_state(i)
            out.append((o, top_face(np.column_stack([cols, rows]), camera, top_height(o.type)),
                        math.atan2(state.xmat[1, 0], state.xmat[0, 0]), state.position[:2]))
        return out
    finally:
        sim.close()


@pytest.mark.parametrize("x, y", [(0.34, 0.3), (0.64, -0.3), (0.5, 0.0)])
def test_every_shape_measures_its_own_size_near_and_far_from_the_camera(x, y):
    """The workspace's corners see a 6 cm object's side from up to 25 degrees off its axis:
    the outline is a third longer there, the top face is not."""
    for (t, size), shape in SHAPES.items():
        if t == "bin":
            continue
        (o, face, yaw, xy), = _faces(SceneSpec(objects=(ObjectSpec(t, "red", x, y, 0.6, size),), seed=0))
        assert size_class(t, face) == size, (t, size, face)
        assert abs(face.long - 2 * max(shape.half_x, shape.half_y)) < 0.004
        assert abs(face.short - 2 * min(shape.half_x, shape.half_y)) < 0.004
        assert math.dist(face.centre, xy) < 0.003
        if t == "block":
            assert abs(math.degrees(math.remainder(face.yaw - yaw, math.pi))) < 4


@pytest.mark.parametrize("axis", ["shapes", "shapes+camera"])
def test_sampled_scenes_give_every_object_its_size_and_each_block_its_yaw(axis):
    errors, n = [], 0
    for seed in range(6):
        scene = sample_scene(seed, SceneConfig(world=WorldConfig("varied", tuple(axis.split("+")))), "eval")
        for o, face, yaw, _ in _faces(scene):
            n += 1
            assert size_class(o.type, face) == o.size, (seed, o)
            if o.type == "block":
                errors.append(abs(math.degrees(math.remainder(face.yaw - yaw, math.pi))))
    assert n >= 20 and errors and np.percentile(errors, 95) < 6


def test_an_outline_too_small_to_measure_is_none():
    from lcil.sim.camera import top_camera

    assert top_face(np.array([[10, 10], [11, 10]]), top_camera(240, 320), 0.06) is None
