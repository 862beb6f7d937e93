"""``lcil record --cameras wrist,front``: extra views beside the top camera, as video
features of the dataset and channels of the MCAP log, read back through LeRobot and
through ``lcil convert``; the top camera's frames do not change with them."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lcil.demos.rollout import DemoSettings, plan_scene
from lcil.scene.objects import SceneError
from lcil.sim.expert import ScriptedExpert
from lcil.sim.table_top import CameraConfig, TableTop
from lcil.sim.views import view_calibration
from recorders.mcap_log import log_path, read_log

LCIL = str(Path(sys.executable).with_name("lcil"))
SMALL = ["--image-size", "64x80", "--quiet", "--workers", "1"]
VIEWS = ("observation.images.wrist", "observation.images.front")


def run_lcil(*args, ok: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run([LCIL, *args], capture_output=True, text=True, timeout=600)
    if ok:
        assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_the_wrist_camera_rides_on_the_hand_and_the_top_view_is_unchanged():
    scene, _, subtasks, _ = plan_scene(3, DemoSettings())
    plain = TableTop(scene, CameraConfig(64, 80))
    sim = TableTop(scene, CameraConfig(64, 80), views=("wrist", "front"))
    try:
        assert np.array_equal(plain.render(), sim.render())  # the extra cameras change nothing the top one sees
        first = {v: sim.render(v) for v in ("wrist", "front")}
        assert all(img.shape == (64, 80, 3) for img in first.values())
        assert not np.array_equal(first["wrist"], first["front"]) and not np.array_equal(first["front"], sim.render())
        for action in ScriptedExpert(sim).plan(subtasks[0]).actions[:15]:  # the hand moves to its cup
            sim.step(action)
        assert np.abs(sim.render("wrist").astype(int) - first["wrist"]).mean() > 5  # the view moved with the hand
        _assert_calibrations_are_the_simulators(sim)
        with pytest.raises(ValueError, match="built without the 'wrist' camera"):
            plain.render("wrist")
    finally:
        plain.close()
        sim.close()
    with pytest.raises(SceneError, match="unknown camera view 'side'"):
        DemoSettings(cameras=("side",))


def _assert_calibrations_are_the_simulators(sim: TableTop) -> None:
    """The views' calibrations put a table point where MuJoCo's cameras see it: the front
    camera's pose in the base frame, the wrist camera's composed with the hand's pose."""
    points = np.array([[0.45, -0.1, 0.0], [0.55, 0.12, 0.05]])
    for view in ("front", "wrist"):
        cal = view_calibration(view, sim.camera.height, sim.camera.width)
        cam = sim._view_ids[view]
        if view == "wrist":
            body = sim.model.cam_bodyid[cam]
            assert sim.model.body(body).name.endswith("panda_hand")
            hand_rot, hand_pos = sim.data.xmat[body].reshape(3, 3), sim.data.xpos[body]
            cal = replace(cal, position=hand_rot @ cal.position + hand_pos, rotation=hand_rot @ cal.rotation)
        local = (points - sim.data.cam_xpos[cam]) @ sim.data.cam_xmat[cam].reshape(3, 3)  # MuJoCo: looks along -z
        f = cal.focal
        mujoco_px = np.stack([cal.width / 2 + f * local[:, 0] / -local[:, 2], cal.height / 2 - f * local[:, 1] / -local[:, 2]], 1)
        assert np.allclose(cal.project(points), mujoco_px, atol=1e-6), view


def test_recorded_views_are_video_features_and_log_channels_that_convert_back(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    out = tmp_path / "lcil" / "views"
    run_lcil("record", "--episodes", "2", "--seed", "0", "--out", str(out), "--cameras", "wrist,front", *SMALL)
    data = LeRobotDataset("lcil/views", root=out)
    assert all(data.meta.features[k]["dtype"] == "video" and tuple(data.meta.features[k]["shape"]) == (64, 80, 3) for k in VIEWS)
    frame = data[5]
    assert all(tuple(frame[k].shape) == (3, 64, 80) for k in ("observation.images.top", *VIEWS))
    assert "observation.images.wrist" in (out / "README.md").read_text()  # the card documents the view
    calibration = json.loads((out / "meta" / "calibration.json").read_text())["cameras"]
    assert calibration["observation.images.front"]["0"]["base_from_camera"] == view_calibration("front", 64, 80).to_dict()["base_from_camera"]
    wrist = calibration["observation.images.wrist"]["0"]
    assert wrist["mounted_on"] == "panda_hand" and "base_from_camera" not in wrist
    assert wrist["hand_from_camera"] == view_calibration("wrist", 64, 80).to_dict()["base_from_camera"]
    assert calibration["observation.images.top"]["0"]["base_from_camera"] != wrist["hand_from_camera"]

    record, settings = read_log(log_path(out.with_name("views.mcap"), 0))
    assert settings["cameras"] == ["wrist", "front"]
    assert all(set(e.views) == {"wrist", "front"} and e.views["wrist"].shape == e.images.shape for e in record.episodes)

    converted = tmp_path / "lcil" / "converted"
    run_lcil("convert", str(out.with_name("views.mcap")), "--out", str(converted))
    again = LeRobotDataset("lcil/converted", root=converted)
    assert len(again) == len(data)
    for k in VIEWS:  # the same frames, within the video codec's loss
        assert float((again[5][k] - frame[k]).abs().mean()) < 0.03

    # appending without the views would leave episodes without them: refused, nothing lost
    proc = run_lcil("record", "--episodes", "1", "--out", str(out), *SMALL, ok=False)
    assert proc.returncode != 0 and "observation.images.front" in proc.stderr and "Traceback" not in proc.stderr
    assert len(LeRobotDataset("lcil/views", root=out)) == len(data)
    proc = run_lcil("record", "--episodes", "1", "--out", str(tmp_path / "x"), "--cameras", "wrist,side", *SMALL, ok=False)
    assert proc.returncode == 2 and "--cameras: unknown camera view 'side'" in proc.stderr and not (tmp_path / "x").exists()
