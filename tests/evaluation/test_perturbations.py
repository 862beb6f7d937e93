"""Perturbations during a command, in the real simulator: each fires as specified, is
logged, is seeded, and never makes the runner crash or hang."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lcil.control.sequencer import DEFAULT_MAX_STEPS
from lcil.evaluation.scenes import command_for
from lcil.evaluation.scoring import score_command
from lcil.scene.objects import WORKSPACE_X, WORKSPACE_Y
from lcil.sim import checks
from lcil.sim.perturb import JOINT_NOISE, PERTURBATIONS, SHIFT, SLIP_RADIUS, CommandFacts, PerturbError, Perturber
from lcil.sim.table_top import TableTop


def _scene(seed: int, kind: str = "sorting"):
    return command_for(seed, kind)


class Recording:
    """A perturber that also keeps what the simulator looked like around each firing."""

    def __init__(self, perturber: Perturber):
        self.p = perturber
        self.before: dict[int, np.ndarray] = {}  # object positions just before the last firing
        self.after: dict[int, np.ndarray] = {}  # and just after it
        self.commanded: list[np.ndarray] = []
        self.executed: list[np.ndarray] = []

    def __getattr__(self, name):
        return getattr(self.p, name)

    def start(self, subtask, sim):
        self._fire(sim, lambda: self.p.start(subtask, sim))

    def actuate(self, action, sim):
        out = self.p.actuate(action, sim)
        self.commanded.append(np.array(action, dtype=np.float32))
        self.executed.append(np.array(out, dtype=np.float32))
        return out

    def after_step(self, sim):
        self._fire(sim, lambda: self.p.after_step(sim))

    def _fire(self, sim, call):
        n, snap = len(self.p.events), self._snapshot(sim)
        call()
        if len(self.p.events) > n:
            self.before, self.after = snap, self._snapshot(sim)

    @staticmethod
    def _snapshot(sim) -> dict[int, np.ndarray]:
        return {i: sim.object_state(i).position.copy() for i in range(len(sim.scene.objects))}


def _run(seed: int, kind: str, perturb: str, monkeypatch):
    """score_command with the expert, keeping the perturber for inspection."""
    import lcil.sim.perturb as perturb_module

    made = []
    original = perturb_module.Perturber

    def recording(*args, **kwargs):
        made.append(Recording(original(*args, **kwargs)))
        return made[-1]

    monkeypatch.setattr(perturb_module, "Perturber", recording)
    scene, command = _scene(seed, kind)
    outcome = score_command(scene, command, "expert", perturb=perturb, kind=command.kind)
    return outcome, made[0]


def _fired(outcome):
    return [e for e in outcome.perturbations if not e["detail"].startswith("skipped")]


def test_displace_slides_the_target_cup_3_to_8_cm_during_the_approach_and_hurts_the_open_loop_oracle(monkeypatch):
    outcome, rec = _run(2, "sorting", "displace", monkeypatch)
    (event,) = _fired(outcome)
    cup = event["object"]
    assert SHIFT[0] <= event["size"] <= SHIFT[1]
    assert event["subtask"] == 0 and 4 <= event["step"] < 12  # during the first pick's approach
    spot = np.array(json.loads(event["detail"].split(" slid to ")[1]))
    assert np.linalg.norm(spot - rec.before[cup][:2]) == pytest.approx(event["size"], abs=1e-3)
    moved = [i for i in rec.before if np.linalg.norm(rec.after[i] - rec.before[i]) > 1e-3]
    assert moved == [cup]  # only the target cup, the first stretch of its slide
    # The expert planned its pick before the cup moved: it closes on nothing.
    assert not outcome.completed and "pick" in outcome.failure


def test_slip_drops_the_held_cup_upright_within_10_cm_below_the_hand(monkeypatch):
    outcome, rec = _run(4, "sorting", "slip", monkeypatch)
    (event,) = _fired(outcome)
    cup = event["object"]
    assert event["subtask"] % 2 == 1  # a place: the transport
    assert rec.before[cup][2] > 0.04 and rec.after[cup][2] < 0.01  # from the lifted hand to the table
    assert 0.0 <= event["size"] <= SLIP_RADIUS
    assert not outcome.completed and "place" in outcome.failure


def test_bin_moves_the_bin_with_its_cups_before_the_place(monkeypatch):
    outcome, rec = _run(3, "kitting", "bin", monkeypatch)
    (event,) = _fired(outcome)
    assert SHIFT[0] <= event["size"] <= SHIFT[1]
    assert event["subtask"] % 2 == 1 and event["step"] == sum(s.steps for s in outcome.subtasks[: event["subtask"]])
    b = event["object"]
    assert np.linalg.norm(rec.after[b][:2] - rec.before[b][:2]) == pytest.approx(event["size"], abs=1e-4)
    # The oracle reads the simulator at the place's start: it follows the bin.
    assert outcome.completed


def test_add_brings_a_covered_cup_into_a_growing_command_and_the_open_loop_run_misses_it(monkeypatch):
    outcome, _ = _run(4, "sorting", "add", monkeypatch)  # "put all the yellow cups in the green bin"
    (event,) = _fired(outcome)
    assert "(the command covers it)" in event["detail"]
    (req,) = outcome.perturbation_checks
    assert req["name"] == "added cup put away" and not req["ok"]
    assert all(s.succeeded for s in outcome.subtasks) and not outcome.completed
    assert outcome.failure.startswith("control: add:")


def test_add_of_a_cup_the_command_does_not_cover_must_be_left_alone(monkeypatch):
    outcome, _ = _run(3, "kitting", "add", monkeypatch)  # "put one blue cup and one yellow cup in the yellow bin"
    (event,) = _fired(outcome)
    assert "(the command does not cover it)" in event["detail"]
    color = event["detail"].split("a new ")[1].split(" cup")[0]
    assert color not in ("blue", "yellow")
    (req,) = outcome.perturbation_checks
    assert req == {"name": "added cup left alone", "ok": True, "reason": None} and outcome.completed


def test_noise_jitters_every_joint_target_and_delays_it_one_step(monkeypatch):
    outcome, rec = _run(2, "sorting", "noise", monkeypatch)
    commanded, executed = np.array(rec.commanded), np.array(rec.executed)
    jitter = executed[1:, :7] - commanded[:-1, :7]  # step t executes step t-1's target, plus noise
    assert abs(jitter.std() - JOINT_NOISE) < 0.002 and abs(jitter.mean()) < 0.002
    assert np.array_equal(executed[1:, 7], commanded[:-1, 7])  # the gripper: delayed, not jittered
    assert outcome.perturbations[0]["size"] == JOINT_NOISE


@pytest.mark.parametrize("perturb", PERTURBATIONS)
def test_every_perturbation_is_seeded_logged_and_ends_within_the_step_budget(perturb):
    for seed, kind in ((5, "sorting"), (6, "kitting")):
        scene, command = _scene(seed, kind)
        a = score_command(scene, command, "expert", perturb=perturb, kind=command.kind)
        b = score_command(scene, command, "expert", perturb=perturb, kind=command.kind)
        assert a.perturbations == b.perturbations and a.completed == b.completed
        assert a.perturbations and all({"step", "subtask", "object", "size", "detail"} <= set(e) for e in a.perturbations)
        assert a.failure is None or a.failure.startswith(("control:", "parser:"))
        assert sum(s.steps for s in a.subtasks) <= DEFAULT_MAX_STEPS * a.expected_subtasks


def test_objects_moved_by_a_perturbation_stay_on_the_free_table(monkeypatch):
    for perturb, seed in (("displace", 7), ("slip", 8), ("add", 10)):
        outcome, rec = _run(seed, "sorting", perturb, monkeypatch)
        for e in _fired(outcome):
            p = rec.after[e["object"]]
            assert WORKSPACE_X[0] <= p[0] <= WORKSPACE_X[1] and WORKSPACE_Y[0] <= p[1] <= WORKSPACE_Y[1]
            assert p[2] < 0.01  # on the table, not in the air


def test_unknown_perturbations_and_missing_spares_are_clear_errors(small_settings):
    with pytest.raises(PerturbError, match="unknown perturbation 'wind'; choose from displace, slip"):
        Perturber("wind", 0, CommandFacts(("pick", "place")))
    scene, command = _scene(2)
    with pytest.raises(PerturbError, match="thesis's sorting and kitting commands"):
        score_command(scene, command.text, "expert", perturb="slip")
    sim = TableTop(scene, small_settings.camera)
    try:
        with pytest.raises(ValueError, match="no spare red cup was built into this scene"):
            sim.add_cup("red", 0.5, 0.0)
    finally:
        sim.close()


def test_move_bin_carries_the_cups_standing_in_it(small_settings):
    from lcil.sim.expert import ExpertStep, ScriptedExpert

    scene, command = _scene(3, "kitting")
    sim = TableTop(scene, small_settings.camera)
    try:
        expert = ScriptedExpert(sim)
        cup, b = scene.graspables[0], scene.bins[0]
        for step in (ExpertStep("pick", cup), ExpertStep("place", b)):
            for a in expert.plan(step).actions:
                sim.step(a)
        sim.settle(0.5)
        assert checks.cup_in_bin(sim, cup, b)
        before = sim.object_state(cup).position.copy()
        sim.move_bin(b, 0.04, -0.03)
        sim.settle(0.5)
        assert checks.cup_in_bin(sim, cup, b)
        assert np.allclose(sim.object_state(cup).position[:2] - before[:2], [0.04, -0.03], atol=0.005)
        assert np.allclose(sim.object_state(b).position[:2], [scene.objects[b].x + 0.04, scene.objects[b].y - 0.03])
    finally:
        sim.close()


def test_lcil_eval_perturb_logs_every_scene_and_refuses_natural_commands(tmp_path):
    from lcil.cli import main

    out = tmp_path / "eval"
    assert main(["eval", "--out", str(out), "--expert", "--scenes", "4", "--perturb", "bin", "--videos", "0",
                 "--workers", "1", "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["perturbation"] == "bin" and metrics["perturbation_events"]["scenes"] == 4
    assert set(metrics["overall"]) >= {"task_completion", "pick", "place", "place_strict", "detection", "attention"}
    log = json.loads((out / "perturbations.json").read_text())
    assert [e["seed"] for e in log] == sorted(e["seed"] for e in log) and len(log) == 4
    assert all(e["events"] for e in log)
    assert "Perturbation `bin`" in (out / "report.md").read_text()
    assert metrics["recovery"] is False and metrics["overall"]["retries"] == 0

    rec = tmp_path / "recovered"
    assert main(["eval", "--out", str(rec), "--expert", "--scenes", "4", "--seed", "2", "--perturb", "displace",
                 "--recovery", "on", "--videos", "0", "--workers", "1", "--quiet"]) == 0
    m = json.loads((rec / "metrics.json").read_text())["overall"]
    assert m["retries"] >= 1 and m["retry_reasons"].get("retry", 0) >= 1
    assert m["task_completion"] > m["task_completion_first_attempt"]
    assert 0 <= m["pick_first_attempt"] < m["pick"]
    assert main(["eval", "--out", str(out), "--expert", "--perturb", "slip", "--commands", "natural"]) == 2


def test_lcil_bench_perturb_sweeps_cells_resumes_and_tabulates(tmp_path, capsys):
    from lcil.cli import main

    out = tmp_path / "sweep"
    argv = ["bench", "perturb", "--out", str(out), "--runners", "expert,expert-recovery",
            "--perturbations", "none,bin", "--scenes", "2", "--workers", "1", "--quiet"]
    assert main(argv) == 0
    cells = {(p, r): json.loads((out / p / r / "metrics.json").read_text())
             for p in ("none", "bin") for r in ("expert", "expert-recovery")}
    assert cells["bin", "expert"]["perturbation"] == "bin" and cells["none", "expert"]["perturbation"] is None
    assert cells["bin", "expert-recovery"]["recovery"] is True and cells["bin", "expert"]["recovery"] is False
    lines = (out / "table.md").read_text().splitlines()
    assert lines[0].startswith("| perturbation | fired / skipped | expert oracle, no recovery | expert oracle, recovery |")
    rows = {line.split(" | ")[0].strip("| "): line for line in lines[2:]}
    assert set(rows) == {"none", "bin"}
    for (p, r), m in cells.items():  # each cell shows its run's own strict task completion
        cell = rows[p].split(" | ")[2 if r == "expert" else 3]
        assert cell.startswith(f"**{m['overall']['task_completion']:.3f}**")
        assert ("retries" in cell) == (r == "expert-recovery")
    fired = cells["bin", "expert"]["perturbation_events"]
    assert rows["bin"].split(" | ")[1] == f"{fired['fired']} / {fired['skipped']}"

    # A second run keeps the finished cells and adds only the new one.
    stamps = {k: (out / k[0] / k[1] / "metrics.json").stat().st_mtime_ns for k in cells}
    assert main(argv[:-6] + ["none,bin,noise", "--scenes", "2", "--workers", "1", "--quiet"]) == 0
    assert all((out / p / r / "metrics.json").stat().st_mtime_ns == t for (p, r), t in stamps.items())
    assert (out / "noise" / "expert" / "metrics.json").exists()
    assert "| noise |" in capsys.readouterr().out

    assert main(["bench", "perturb", "--out", str(out), "--runners", "expert,robot"]) == 2
    assert main(["bench", "perturb", "--out", str(out), "--perturbations", "shove", "--runners", "expert"]) == 2
    assert main(["bench", "perturb", "--out", str(out)]) == 2  # the lcil runners need a checkpoint
    assert "need --policy" in capsys.readouterr().err


def test_a_sweep_cell_is_done_for_the_same_checkpoint_however_its_path_is_spelled(tmp_path, monkeypatch):
    from lcil.evaluation.perturb_table import cell_dir, done

    monkeypatch.chdir(tmp_path)
    cell = cell_dir(tmp_path / "sweep", "bin", "lcil-recovery")
    cell.mkdir(parents=True)
    (cell / "metrics.json").write_text(json.dumps({"scenes": 600, "first_seed": 0, "controller": "ckpt/model", "on_move": "restart"}))
    root = tmp_path / "sweep"
    assert done(root, "bin", "lcil-recovery", 600, 0, str(tmp_path / "ckpt" / "model"), "restart")
    assert not done(root, "bin", "lcil-recovery", 600, 0, str(tmp_path / "ckpt" / "model"), "follow")
    assert not done(root, "bin", "lcil-recovery", 120, 0, "ckpt/model", "restart")
    assert not done(root, "bin", "lcil-recovery", 600, 0, "other/model", "restart")
    assert not done(root, "bin", "lcil-recovery", 600, 0, "expert", "restart")
