"""``lcil record --world``: each episode's world lands in meta/world.json, its camera in
meta/calibration.json, and appending thesis episodes keeps both right."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import WorldConfig, WorldSpec
from lcil.sim.camera import scene_camera, top_camera
from recorders.merge import dataset_seeds
from recorders.world_meta import episode_worlds

LCIL = str(Path(sys.executable).with_name("lcil"))
SMALL = ["--image-size", "64x80", "--quiet"]


def run_lcil(*args) -> subprocess.CompletedProcess:
    proc = subprocess.run([LCIL, *args], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_each_episode_records_its_world_and_its_cameras_pose(tmp_path):
    out = tmp_path / "lcil" / "varied"
    run_lcil("record", "--episodes", "3", "--seed", "0", "--out", str(out), "--world", "varied", *SMALL)
    run_lcil("record", "--episodes", "2", "--out", str(out), *SMALL)  # appended in the thesis world
    seeds = dataset_seeds(out)
    worlds = episode_worlds(out)
    assert len(worlds) == len(seeds) == 5
    assert all(w is not None for w in worlds[:3]) and worlds[3:] == [None, None]
    calibration = json.loads((out / "meta" / "calibration.json").read_text())["cameras"]["observation.images.top"]
    for e, (seed, saved) in enumerate(zip(seeds, worlds)):
        if saved is None:
            assert calibration[str(e)] == top_camera(64, 80).to_dict()
            continue
        # the file holds what the sampler draws for that seed: a user can rebuild or filter by it
        world = sample_scene(seed, SceneConfig(world=WorldConfig.preset("varied"))).world
        assert WorldSpec.from_dict(saved) == world and saved["preset"] == "varied"
        assert calibration[str(e)] == scene_camera(64, 80, world).to_dict()
        assert not np.allclose(calibration[str(e)]["base_from_camera"], top_camera(64, 80).to_dict()["base_from_camera"])
    card = (out / "README.md").read_text()
    assert "meta/world.json" in card
    # lcil train's top-up records thesis episodes: refused here, before anything is written
    proc = subprocess.run([LCIL, "train", "--dataset", str(out), "--episodes", "9", "--output", str(tmp_path / "train")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and "some of the varied world" in proc.stderr and "--episodes 5" in proc.stderr, proc.stderr[-2000:]
    assert len(dataset_seeds(out)) == 5 and not (tmp_path / "train").exists()
    runs = [json.loads(x) for x in out.with_name("varied.mcap").joinpath("runs.jsonl").read_text().splitlines()]
    assert [r["settings"]["scene"]["world"]["name"] for r in runs] == ["varied", "thesis"]


def test_a_world_axis_without_the_varied_world_is_refused_before_recording(tmp_path):
    out = tmp_path / "data"
    proc = subprocess.run([LCIL, "record", "--axis", "lighting", "--episodes", "1", "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--axis lighting needs --world varied" in proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()
    proc = subprocess.run([LCIL, "eval", "--axis", "weather", "--out", str(out), "--expert", "--scenes", "2"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "weather" in proc.stderr and not out.exists()
