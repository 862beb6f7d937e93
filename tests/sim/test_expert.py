"""The scripted expert on real physics: a seeded sample of whole commands."""

import numpy as np

from lcil.sim import checks
from lcil.sim.expert import ExpertStep, ScriptedExpert, closest_equivalent_yaw, natural_yaw
from lcil.scene.sampler import sample_scene
from lcil.sim.table_top import TableTop
from lcil.demos.rollout import record_command

SAMPLE_SEEDS = range(500, 530)  # the full 500-scene figure is in BENCHMARKS.md


def test_expert_succeeds_on_a_seeded_sample(small_settings):
    ok = failed = 0
    failures = []
    for seed in SAMPLE_SEEDS:
        record = record_command(seed, small_settings)
        ok += len(record.successful())
        failed += len(record.failures())
        failures += [f"seed {seed}: {e.failure}" for e in record.failures()]
        # Sub-tasks alternate pick / place, and every frame has the instruction's labels.
        for ep in record.episodes:
            assert ep.action == ("pick" if ep.subtask_index % 2 == 0 else "place")
            assert ep.target_mask[ep.target_slot] == 1
            assert ep.states.shape == ep.actions.shape == (ep.length, 8)
            assert ep.images.shape[0] == ep.length
    assert ok + failed >= 90
    assert ok / (ok + failed) >= 0.99, failures


def test_pick_lifts_the_right_cup_and_place_leaves_it_in_the_bin(small_settings):
    scene = sample_scene(3)
    sim = TableTop(scene, small_settings.camera)
    try:
        expert = ScriptedExpert(sim)
        cup, bin_index = scene.graspables[0], scene.bins[0]
        others = {i: sim.object_state(i).position.copy() for i in scene.graspables if i != cup}
        for action in expert.plan(ExpertStep("pick", cup)).actions:
            sim.step(action)
        assert checks.pick_failure(sim, cup) is None
        assert sim.object_state(cup).position[2] > 0.1
        for i, p in others.items():  # nothing else moved
            assert np.allclose(sim.object_state(i).position, p, atol=2e-3)
        for action in expert.plan(ExpertStep("place", bin_index)).actions:
            sim.step(action)
        assert checks.place_failure(sim, cup, bin_index) is None
        assert checks.cup_in_bin(sim, cup, bin_index)
        # The place ends at home, so the next pick starts with the camera's view clear.
        assert np.allclose(sim.tcp_position(), [0.20, 0.0, 0.42], atol=5e-3)
    finally:
        sim.close()


def test_failed_pick_is_detected(small_settings):
    """Closing on empty air next to the cup is reported as a failed pick."""
    scene = sample_scene(3)
    sim = TableTop(scene, small_settings.camera)
    try:
        expert = ScriptedExpert(sim)
        cup = scene.graspables[0]
        for action in expert.plan(ExpertStep("pick", scene.bins[0])).actions:  # grasp at the bin's centre instead
            sim.step(action)
        assert "was not lifted" in checks.pick_failure(sim, cup)
    finally:
        sim.close()


def test_yaw_helpers():
    assert np.isclose(natural_yaw(1.0, 0.0), -np.pi / 2)  # the Panda hand at its rest posture
    assert np.isclose(closest_equivalent_yaw(0.1, np.pi), 0.1 + np.pi)
    assert np.isclose(closest_equivalent_yaw(-3.0, 0.0), -3.0 + np.pi)
