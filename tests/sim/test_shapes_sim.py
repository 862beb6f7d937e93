"""The shapes axis's objects in MuJoCo: each shape and size builds, its ground-truth box
is where the camera sees it, and the expert grasps it at its yaw (issue 15)."""

import math

import numpy as np
import pytest

from lcil.demos.rollout import DemoSettings, record_command
from lcil.scene.objects import GRASPABLE_TYPES, SHAPES, SIZES, ObjectSpec, SceneSpec
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import WorldConfig
from lcil.sim import checks
from lcil.sim.expert import ExpertStep, ScriptedExpert, block_grasp_yaw, natural_yaw
from lcil.sim.table_top import CameraConfig, TableTop

KINDS = [(t, s) for t in GRASPABLE_TYPES for s in SIZES]


def _closing_yaw(sim: TableTop) -> float:
    _, rot = sim.ik.forward(sim.state()[:7].astype(float))
    return math.atan2(rot[1, 1], rot[0, 1])


@pytest.mark.parametrize("obj_type,size", KINDS)
def test_each_shape_and_size_is_picked_at_its_yaw_and_placed_upright(obj_type, size):
    """A turned object (0.7 rad), into a bin of the other size class; the pick closes
    across a block's short side, the place leaves it standing in the slot."""
    bin_size = "large" if size == "small" else "small"
    scene = SceneSpec(objects=(ObjectSpec(obj_type, "red", 0.45, 0.18, 0.7, size), ObjectSpec("bin", "blue", 0.50, -0.15, 0.3, bin_size)), seed=0)
    sim = TableTop(scene, CameraConfig(96, 128))
    try:
        start = sim.object_state(0)
        # The ground truth's box holds every pixel the segmentation gives the object.
        rows, cols = np.nonzero(sim.segmentation() == 0)
        x1, y1, x2, y2 = start.bbox * [128, 96, 128, 96]
        assert cols.min() >= x1 - 1 and cols.max() <= x2 + 1 and rows.min() >= y1 - 1 and rows.max() <= y2 + 1
        assert (x2 - x1) * (y2 - y1) <= 1.6 * (np.ptp(cols) + 1) * (np.ptp(rows) + 1)  # and is tight

        expert = ScriptedExpert(sim)
        for action in expert.plan(ExpertStep("pick", 0)).actions:
            sim.step(action)
        assert checks.pick_failure(sim, 0) is None
        if obj_type == "block":  # closed across the short side: perpendicular to the block's long axis
            long_axis = math.atan2(start.xmat[1, 0], start.xmat[0, 0])
            assert abs(math.remainder(_closing_yaw(sim) - (long_axis + math.pi / 2), math.pi)) < math.radians(3)
        for action in expert.plan(ExpertStep("place", 1)).actions:
            sim.step(action)
        sim.settle(0.3)
        assert checks.place_failure(sim, 0, 1) is None
    finally:
        sim.close()


def test_the_object_table_carries_each_objects_size_and_a_blocks_grasp_turn():
    """Ground truth's table on seeded shapes scenes: the size column is the size class,
    the turn columns how far the expert's wrist turns for a block as it lies now, (0, 0)
    for round objects."""
    from lcil.scene.object_table import table_turn
    from lcil.scene.objects import decode_class

    blocks = 0
    for seed in (1, 2, 3):
        scene = sample_scene(seed, SceneConfig(world=WorldConfig.preset("varied", "shapes")))
        sim = TableTop(scene, CameraConfig(96, 128))
        try:
            table, objects = sim.object_table()
            for row, i in zip(table, objects):
                o = sim.object_state(i)
                assert decode_class(row[0])[0] == o.spec.type and row[7] == SIZES.index(o.spec.size)
                if o.spec.type == "block":
                    blocks += 1
                    x, y, yaw = float(o.position[0]), float(o.position[1]), math.atan2(o.xmat[1, 0], o.xmat[0, 0])
                    assert abs(natural_yaw(x, y) + table_turn(row) - block_grasp_yaw(x, y, yaw)) < 1e-5
                else:
                    assert table_turn(row) is None
        finally:
            sim.close()
    assert blocks > 0


def test_a_block_grasp_takes_the_half_turn_nearer_the_wrist():
    for yaw in np.linspace(-math.pi, math.pi, 13):
        g = block_grasp_yaw(0.5, 0.1, float(yaw))
        assert abs(math.remainder(g - (yaw + math.pi / 2), math.pi)) < 1e-9
        assert abs(math.remainder(g - natural_yaw(0.5, 0.1), 2 * math.pi)) <= math.pi / 2 + 1e-9


@pytest.mark.parametrize("size", SIZES)
def test_bins_of_both_sizes_hold_four_objects_in_their_slots(size):
    """Four large objects stood in a bin's slots stand apart, inside it, and fill it."""
    b = ObjectSpec("bin", "green", 0.5, 0.0, 0.2, size)
    inside = tuple(ObjectSpec(t, "red", *b.bin_slot_xy(k), 0.9, "large") for k, t in enumerate(("block", "cylinder", "cup", "block")))
    sim = TableTop(SceneSpec(objects=(*inside, b), seed=0), CameraConfig(64, 80))
    try:
        slots = [b.bin_slot_xy(k) for k in range(4)]
        offset = SHAPES[("bin", size)].slot_offset
        assert all(math.isclose(math.hypot(x - 0.5, y), offset * math.sqrt(2)) for x, y in slots)
        sim.settle(0.5)
        for i in range(4):
            assert checks.cup_in_bin(sim, i, 4), i  # upright, on the table, inside the walls
        assert sim.free_slot(4) is None and sim.scene.room(4) == 0
        assert [i for i, _ in sim.free_objects()] == [4]  # a bin's contents are not on the table
    finally:
        sim.close()


def test_expert_records_whole_commands_on_seeded_shapes_scenes():
    """Every sub-task of a seeded sample succeeds, and the labels name each type."""
    settings = DemoSettings(scene=SceneConfig(world=WorldConfig.preset("varied", "shapes")), camera=CameraConfig(64, 80))
    ok = failed = 0
    nouns = set()
    failures = []
    for seed in range(700, 712):
        record = record_command(seed, settings, images=False)
        ok += len(record.successful())
        failed += len(record.failures())
        failures += [f"seed {seed}: {e.failure}" for e in record.failures()]
        nouns |= {ep.canonical_task.split()[-1] for ep in record.episodes if ep.action == "pick"}
    assert ok >= 25 and failed == 0, failures
    assert {"block", "cylinder"} <= nouns


def test_a_shapes_recording_keeps_sizes_and_class_ids_in_dataset_and_log(tmp_path):
    """`lcil record --axis shapes` on two commands' episodes: the LeRobot dataset's object
    tables carry the new types' class ids, the tasks name them, and both MCAP
    encodings give the scene back with every size and yaw."""
    import pyarrow.parquet as pq

    from lcil.scene.object_table import SLOT_FEATURES
    from lcil.scene.objects import decode_class
    from recorders.mcap_log import read_log, write_log
    from recorders.record import RecordRequest, record

    settings = DemoSettings(scene=SceneConfig(world=WorldConfig.preset("varied", "shapes")), camera=CameraConfig(64, 80))
    root = tmp_path / "lcil" / "shapes"
    record(RecordRequest(out=root, episodes=4, seed=5, workers=1, settings=settings, progress=False))
    tables = [pq.read_table(p) for p in sorted((root / "data").glob("chunk-*/file-*.parquet"))]
    rows = np.concatenate([np.array(t.column("observation.environment_state").to_pylist()) for t in tables])
    slots = rows.reshape(-1, SLOT_FEATURES)
    kinds = {decode_class(c)[0] for c in slots[:, 0] if c}
    assert kinds - {"cup", "bin"}, kinds  # seeds 5-6 hold blocks or cylinders
    filled = slots[slots[:, 0] > 0]
    assert set(filled[:, 7].tolist()) <= {0.0, 1.0}  # the size column: size classes
    blocks = np.array([decode_class(c)[0] == "block" for c in filled[:, 0]])
    assert (filled[~blocks, 8:] == 0).all() and (filled[blocks, 8] == 1).all()
    assert ((filled[blocks, 9] >= 0) & (filled[blocks, 9] <= 1)).all()
    tasks = pq.read_table(root / "meta" / "tasks.parquet").to_pandas()
    assert any(("block" in t or "cylinder" in t) for t in tasks.index.astype(str).tolist() + tasks.iloc[:, 0].astype(str).tolist())

    rec = record_command(5, settings, max_subtasks=2)
    for encoding in ("json", "ros2"):
        back, _ = read_log(write_log(rec, tmp_path / f"log_{encoding}.mcap", encoding=encoding))
        assert back.scene.objects == rec.scene.objects
