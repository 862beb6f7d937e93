"""``lcil eval --world`` and ``lcil bench worlds``: the same scenes in another world, scored
with the same keys, one table and one plot for the sweep."""

import json
import subprocess
import sys
from pathlib import Path

from lcil.evaluation.scenes import command_for, scene_plan
from lcil.scene.world import WorldConfig

LCIL = str(Path(sys.executable).with_name("lcil"))


def test_an_evaluation_scene_keeps_its_layout_and_command_in_every_world():
    for seed, kind in scene_plan(6, 40):
        plain_scene, plain_command = command_for(seed, kind)
        for axis in ("lighting", "clutter", "looks"):
            scene, command = command_for(seed, kind, WorldConfig.preset("varied", axis))
            assert scene.objects == plain_scene.objects and command == plain_command
            assert scene.world is not None and scene.world.axes


def test_the_world_sweep_runs_each_row_and_writes_one_table_and_plot(tmp_path):
    out = tmp_path / "worlds"
    proc = subprocess.run(
        [LCIL, "bench", "worlds", "--runners", "expert", "--worlds", "thesis,camera", "--scenes", "2", "--seed", "7",
         "--workers", "1", "--quiet", "--out", str(out)],
        capture_output=True, text=True, timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    thesis = json.loads((out / "thesis" / "expert" / "metrics.json").read_text())
    camera = json.loads((out / "camera" / "expert" / "metrics.json").read_text())
    assert thesis["world"] == "thesis" and camera["world"] == "varied/camera"
    for m in (thesis, camera):  # the keys every evaluation keeps
        for group in ("sorting", "kitting", "overall"):
            assert {"detection", "attention", "pick", "place", "place_strict", "task_completion"} <= set(m[group])
    assert thesis["overall"]["counts"]["commands"] == camera["overall"]["counts"]["commands"] == 2
    table = (out / "table.md").read_text()
    assert "| thesis |" in table and "| varied, axis camera |" in table and "| varied, axis lighting |" not in table
    assert (out / "completion_by_world.png").stat().st_size > 1000
    from lcil.evaluation.world_table import plotted_rows

    assert plotted_rows(out, ("expert",)) == ["thesis", "camera"]  # the plot's bars: rows not run have none
    # a finished cell is kept: the second run evaluates nothing
    again = subprocess.run(
        [LCIL, "bench", "worlds", "--runners", "expert", "--worlds", "thesis,camera", "--scenes", "2", "--seed", "7",
         "--workers", "1", "--quiet", "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )
    assert again.returncode == 0 and "thesis / expert" not in again.stderr


def test_the_world_sweep_refuses_an_unknown_row_before_any_work(tmp_path):
    proc = subprocess.run([LCIL, "bench", "worlds", "--runners", "expert", "--worlds", "thesis,fog", "--out", str(tmp_path / "w")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "unknown world row 'fog'" in proc.stderr and not (tmp_path / "w").exists()


def _cups_and_bins_detector(folder: Path) -> Path:
    """An untrained network that labels the thesis's 13 classes, saved as a detector."""
    import torch

    from lcil.perception.learned import CONFIG_FILE, THESIS_CLASSES, WEIGHTS_FILE, NetConfig, PixelNet

    folder.mkdir()
    config = NetConfig(width=4, classes=THESIS_CLASSES)
    torch.save(PixelNet(config).state_dict(), folder / WEIGHTS_FILE)
    (folder / CONFIG_FILE).write_text(json.dumps(config.to_dict()))
    return folder


def test_the_world_sweep_refuses_a_cups_and_bins_detector_for_its_shapes_row(tmp_path):
    """A detector folder whose network labels the thesis's 13 classes cannot read the shapes
    row; the sweep says so before any work (without that row it would run)."""
    det = _cups_and_bins_detector(tmp_path / "det")
    proc = subprocess.run([LCIL, "bench", "worlds", "--runners", "expert", "--worlds", "thesis,shapes", "--object-detector", str(det),
                           "--out", str(tmp_path / "w")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and f"--object-detector {det} was trained on cups and bins only" in proc.stderr, proc.stderr[-2000:]
    assert not (tmp_path / "w").exists()


def test_the_all_row_and_the_detector_bench_refuse_a_cups_and_bins_detector(tmp_path):
    """The all row (every axis: looks and the shapes together) reads through
    --all-detector (default --detector), which must then know the shapes; so must the
    detection bench's --learned for it. Both say so before any work; the detection
    bench's default rows leave the all row out for such a network (the look rows stay)."""
    det = _cups_and_bins_detector(tmp_path / "det")
    proc = subprocess.run([LCIL, "bench", "worlds", "--runners", "expert", "--worlds", "looks,all", "--detector", str(det),
                           "--out", str(tmp_path / "w")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and f"--detector {det} was trained on cups and bins only" in proc.stderr, proc.stderr[-2000:]
    proc = subprocess.run([LCIL, "bench", "worlds", "--runners", "expert", "--worlds", "looks,all", "--detector", "hue",
                           "--all-detector", str(det), "--out", str(tmp_path / "w")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and f"--all-detector {det} was trained on cups and bins only" in proc.stderr, proc.stderr[-2000:]
    assert not (tmp_path / "w").exists()
    proc = subprocess.run([LCIL, "bench", "detector", "--world", "varied", "--axis", "all", "--learned", str(det), "--scenes", "2",
                           "--out", str(tmp_path / "d")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "cups and bins only, and the all row(s) hold the shapes" in proc.stderr, proc.stderr[-2000:]
    assert not (tmp_path / "d").exists()
    proc = subprocess.run([LCIL, "bench", "detector", "--world", "varied", "--axis", "looks", "--learned", str(det), "--scenes", "1",
                           "--out", str(tmp_path / "d")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = json.loads((tmp_path / "d" / "metrics.json").read_text())["axes"]
    assert list(rows) == ["thesis", "looks"] and rows["looks"]["hue"]["objects"] > 0
    from lcil.evaluation.detection_bench import world_rows

    assert list(world_rows(None, det)) == ["thesis", "lighting", "table", "camera", "clutter", "looks"]
    assert list(world_rows(None, None))[-1] == "all"


def test_the_world_sweep_reads_the_look_rows_and_the_object_rows_through_their_own_detectors(tmp_path):
    """--detector serves the thesis and look rows, --object-detector (the hue detector by
    default) the object rows, in one sweep: a cups-and-bins network need not read the
    shapes row, and each cell's metrics name the detector it ran with."""
    det = _cups_and_bins_detector(tmp_path / "det")
    out = tmp_path / "w"
    proc = subprocess.run([LCIL, "bench", "worlds", "--runners", "expert", "--worlds", "thesis,shapes", "--detector", str(det),
                           "--scenes", "2", "--workers", "1", "--quiet", "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    thesis = json.loads((out / "thesis" / "expert" / "metrics.json").read_text())
    shapes = json.loads((out / "shapes" / "expert" / "metrics.json").read_text())
    assert thesis["detector"] == str(det) and shapes["detector"] == "hue"
    assert shapes["overall"]["task_completion"] == 1.0  # the hue detector reads the shapes for the expert
    table = (out / "table.md").read_text()
    assert "| thesis |" in table and "| varied, axis shapes |" in table


def _expert_eval(out, axis: str, seed: int) -> dict:
    """``lcil eval --expert`` on two scenes of the varied world's ``axis``: its metrics."""
    proc = subprocess.run([LCIL, "eval", "--expert", "--scenes", "2", "--seed", str(seed), "--workers", "1", "--videos", "0",
                           "--quiet", "--world", "varied", "--axis", axis, "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((out / "metrics.json").read_text())


def test_lcil_eval_scores_the_world_it_is_given(tmp_path):
    metrics = _expert_eval(tmp_path / "e", "lighting", 11)
    assert metrics["world"] == "varied/lighting" and metrics["detector"] == "hue"
    assert metrics["overall"]["counts"]["commands"] == 2


def test_the_runner_picks_the_size_the_words_name_and_the_scorer_checks_it():
    """Two red blocks, one of each size: with ground-truth tables the oracle takes the
    one the words name, and a step that names no size is not the command's expansion."""
    from lcil.evaluation.scoring import score_command
    from lcil.scene.commands import Command, ObjectPhrase
    from lcil.scene.objects import ObjectSpec, SceneSpec

    scene = SceneSpec(objects=(ObjectSpec("block", "red", 0.40, -0.02, 0.3, "small"), ObjectSpec("block", "red", 0.42, 0.20, 1.1, "large"),
                               ObjectSpec("bin", "blue", 0.55, -0.22, 0.2, "small")), seed=0)
    command = Command("kitting", (ObjectPhrase("block", "red", 1, "large"),), ObjectPhrase("bin", "blue"))
    assert command.text == "put one large red block in the blue bin"
    outcome = score_command(scene, command, "expert", detector=False)
    assert outcome.completed and outcome.subtask_generation, outcome.failure
    # The small block would be nearer the hand's home: the words, not the distance, chose.
    from lcil.sim.checks import fitting_objects
    from lcil.sim.table_top import TableTop

    sim = TableTop(scene)
    try:
        assert fitting_objects(sim, "block", "red") == [0, 1] and fitting_objects(sim, "block", "red", "large") == [1]
    finally:
        sim.close()


def test_lcil_eval_runs_the_crowd_axis_and_refuses_what_it_does_not_cover(tmp_path):
    metrics = _expert_eval(tmp_path / "crowd", "crowd", 3)
    counts = metrics["overall"]["counts"]
    assert metrics["world"] == "varied/crowd" and counts["commands"] == 2 and counts["objects"] >= 14
    assert metrics["overall"]["task_completion"] == 1.0
    for extra, message in ((["--perturb", "displace"], "--perturb moves and adds cups"),
                           (["--commands", "natural"], "runs the thesis commands")):
        refused = subprocess.run([LCIL, "eval", "--expert", "--scenes", "2", "--world", "varied", "--axis", "crowd",
                                  *extra, "--out", str(tmp_path / "no")], capture_output=True, text=True, timeout=120)
        assert refused.returncode == 2 and message in refused.stderr, refused.stderr[-2000:]
    assert not (tmp_path / "no").exists()


def test_lcil_eval_reads_the_shapes_axis_with_the_hue_detector(tmp_path):
    """The default detector reads the shapes' types, sizes and yaws there (issue 15)."""
    metrics = _expert_eval(tmp_path / "shapes", "shapes", 5)
    assert metrics["world"] == "varied/shapes" and metrics["detector"] == "hue"
    assert metrics["overall"]["counts"]["commands"] == 2
    assert metrics["overall"]["task_completion"] == 1.0 and metrics["overall"]["detection"] == 1.0
