"""The crowd axis in MuJoCo: a full object table, every object where the camera and the
detector see it, and the expert through whole commands (issue 15)."""

import numpy as np

from lcil.demos.rollout import DemoSettings, record_command
from lcil.perception.detector import ColorDetector
from lcil.perception.scoring import DetectionScore, table_rows
from lcil.scene.object_table import SLOTS
from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import WorldConfig
from lcil.sim.table_top import CameraConfig, TableTop

CROWD = SceneConfig(world=WorldConfig.preset("varied", "crowd"))


def test_a_ten_object_scene_fills_the_table_and_the_detector_finds_every_object():
    seed = next(s for s in range(100) if len(sample_scene(s, CROWD, "eval").objects) == SLOTS)
    sim = TableTop(sample_scene(seed, CROWD, "eval"))
    try:
        table, objects = sim.object_table()
        assert (table[:, 0] > 0).all() and sorted(objects) == list(range(SLOTS))
        image = sim.render()
        score = DetectionScore()
        score.add(table_rows(table), [(d.class_id, d.bbox, d.point) for d in ColorDetector().table_detections(image)],
                  image.shape[:2])
        assert score.detected == score.objects == SLOTS and score.false_positives == 0
        found, _ = ColorDetector().object_table(image)
        assert np.array_equal(found[:, 0], table[:, 0])  # the same classes in the same slots
    finally:
        sim.close()


def test_expert_records_whole_commands_on_seeded_crowd_scenes():
    settings = DemoSettings(scene=CROWD, camera=CameraConfig(64, 80))
    ok, failures, most = 0, [], 0
    for seed in range(900, 906):
        record = record_command(seed, settings, images=False)
        ok += len(record.successful())
        failures += [f"seed {seed}: {e.failure}" for e in record.failures()]
        most = max(most, len(record.scene.objects))
    assert ok >= 12 and not failures, failures
    assert most >= 8


def test_a_crowd_recording_fills_more_than_six_slots_and_its_card_says_so(tmp_path):
    import pyarrow.parquet as pq

    from lcil.scene.object_table import SLOT_FEATURES
    from recorders.record import RecordRequest, record

    root = tmp_path / "lcil" / "crowd"
    record(RecordRequest(out=root, episodes=4, seed=5, workers=1, settings=DemoSettings(scene=CROWD, camera=CameraConfig(48, 64)),
                         progress=False))
    tables = [pq.read_table(p) for p in sorted((root / "data").glob("chunk-*/file-*.parquet"))]
    rows = np.concatenate([np.array(t.column("observation.environment_state").to_pylist()) for t in tables])
    filled = (rows.reshape(len(rows), SLOTS, SLOT_FEATURES)[:, :, 0] > 0).sum(axis=1)
    assert filled.max() >= 7 and filled.min() >= 6  # a pick's table lists every loose object; places may have put some away
    card = (root / "README.md").read_text()
    assert "The crowd axis lays out 7-10 objects a scene" in card
