"""Recovery: the FSM's retry states on scripted sub-tasks, and each recovery path in the
real simulator on seeded scenes (the expert drives; the perturbations are real)."""

from __future__ import annotations

import numpy as np
import pytest

from lcil.control.runner import TRACK_EVERY
from lcil.control.sequencer import MAX_GROWTHS, MAX_RESTARTS, MAX_RETRIES, Recovery, Sequencer, Status
from lcil.evaluation.scenes import command_for
from lcil.evaluation.scoring import score_command
from test_sequencer import FakeWorld, Step  # the sequencer tests' scripted sub-task and gripper


class Flaky:
    """Closes on nothing for the first ``fail`` picks, then holds a cup; places open wide.
    ``slip_at``: on that place attempt the fingers close past the cup halfway through."""

    def __init__(self, fail=0, slip_at=None):
        self.fail, self.slip_at = fail, slip_at
        self.picks = self.places = 0

    def start(self, subtask, observation):
        self.kind, self.t = subtask.action, 0
        if self.kind == "pick":
            self.picks += 1
        else:
            self.places += 1

    def act(self, observation):
        self.t += 1
        a = np.zeros(8)
        if self.kind == "pick":
            a[7] = 0.0 if self.picks <= self.fail else 0.05
        else:
            a[7] = 0.0 if self.places == self.slip_at and self.t == 2 else (0.05 if self.t < 4 else 0.08)
        return a

    @property
    def phase(self):
        return min(1.0, self.t / 4)


def test_a_failed_pick_is_retried_and_then_succeeds():
    result = Sequencer([Step("pick"), Step("place")], Flaky(fail=1), max_steps=10, recovery=Recovery()).run(FakeWorld())
    assert [(s.slot, s.attempt, s.status) for s in result.states] == [(0, 0, Status.FAILED), (0, 1, Status.DONE), (1, 0, Status.DONE)]
    assert result.completed and result.retries[0].retry_reason == "retry: pick: the gripper closed on nothing"


def test_retries_are_bounded():
    result = Sequencer([Step("pick"), Step("place")], Flaky(fail=99), max_steps=10, recovery=Recovery()).run(FakeWorld())
    assert [s.attempt for s in result.states if s.status is not Status.PENDING] == list(range(MAX_RETRIES + 1))
    assert not result.completed and result.failure.slot == 0
    assert result.states[-1].status is Status.PENDING  # the place never ran


def test_a_moved_target_restarts_the_state_on_a_budget_of_its_own():
    # Every look during a pick's first steps says its cup moved: the pick is stopped and
    # started again MAX_RESTARTS times, then it runs to its end, which fails twice (Flaky)
    # and gets its MAX_RETRIES as if nothing had moved.
    moved = lambda state: "pick: it moved" if state.subtask.action == "pick" and state.steps == 2 else None  # noqa: E731
    restarts = []

    def track(state):  # says "moved" MAX_RESTARTS times, then never again
        if len(restarts) < MAX_RESTARTS and moved(state):
            restarts.append(state.attempt)
            return moved(state)
        return None

    limited = Recovery(track=track)
    result = Sequencer([Step("pick"), Step("place")], Flaky(fail=MAX_RESTARTS + 1), max_steps=10, recovery=limited).run(FakeWorld())
    reasons = [s.retry_reason for s in result.states]
    assert reasons[: MAX_RESTARTS + 1] == [None] + ["moved: pick: it moved"] * MAX_RESTARTS
    assert all(s.moved and s.steps == 2 for s in result.states[:MAX_RESTARTS])
    assert result.completed and [s.attempt for s in result.states if s.slot == 0] == list(range(MAX_RESTARTS + MAX_RETRIES))

    endless = Sequencer([Step("pick"), Step("place")], Flaky(), max_steps=10, recovery=Recovery(track=moved)).run(FakeWorld())
    assert sum(s.moved for s in endless.states) == MAX_RESTARTS + MAX_RETRIES + 1  # bounded, then it gives up
    assert not endless.completed and endless.failure.reason == "pick: it moved"


def test_without_recovery_a_failure_ends_the_command():
    result = Sequencer([Step("pick"), Step("place")], Flaky(fail=1), max_steps=10).run(FakeWorld())
    assert [s.status for s in result.states] == [Status.FAILED, Status.PENDING] and not result.retries


def test_a_cup_that_leaves_the_hand_sends_the_machine_back_to_its_pick():
    result = Sequencer([Step("pick"), Step("place")], Flaky(slip_at=1), max_steps=10, recovery=Recovery()).run(FakeWorld())
    assert [(s.subtask.action, s.attempt, s.status) for s in result.states] == [
        ("pick", 0, Status.DONE), ("place", 0, Status.FAILED), ("pick", 1, Status.DONE), ("place", 1, Status.DONE),
    ]
    assert result.states[1].slipped and result.states[2].retry_reason.startswith("slip:") and result.completed


def test_a_missed_place_is_tried_once_more_and_a_command_grows_a_bounded_number_of_times():
    grows = []

    def grow():
        grows.append(1)
        return [Step("pick"), Step("place")]

    # Every place looks missed: each gets one more try, then the machine moves on.
    rec = Recovery(place_missed=lambda pick, place: True, grow=grow)
    result = Sequencer([Step("pick"), Step("place")], Flaky(), max_steps=10, recovery=rec).run(FakeWorld())
    missed, grown = "place: the cup was seen outside the bin after the place", "grow: the command covers objects that appeared"
    assert [(s.slot, s.retry_reason) for s in result.states] == [
        (0, None), (1, None), (0, missed), (1, missed),
        (2, grown), (3, grown), (2, missed), (3, missed),
        (4, grown), (5, grown), (4, missed), (5, missed),
    ]
    assert len(grows) == MAX_GROWTHS and len(result.final()) == 2 + 2 * MAX_GROWTHS and result.completed


# -- in the simulator: each recovery path on a seeded scene ------------------------------------


def _score(seed, kind, perturb, recovery=True, on_move="restart"):
    scene, command = command_for(seed, kind)
    return score_command(scene, command, "expert", perturb=perturb, kind=command.kind, recovery=recovery, on_move=on_move)


def test_a_displaced_cup_costs_a_retried_pick_that_then_succeeds():
    # on_move="follow": the oracle's plan does not follow the table, so its pick closes on
    # nothing where the cup was, and the retry from home (a fresh look) gets it.
    off, on = _score(2, "sorting", "displace", recovery=False), _score(2, "sorting", "displace", on_move="follow")
    assert not off.completed and on.completed
    first, retry = on.attempts[0], on.attempts[1]
    assert first.action == retry.action == "pick" and not first.success and retry.success
    assert retry.retry_reason.startswith("retry: pick:") and not on.completed_first_attempt


def test_a_cup_seen_moving_during_the_approach_restarts_the_pick_from_home():
    on = _score(2, "sorting", "displace")  # on_move="restart", the default
    assert on.completed and not on.completed_first_attempt
    first, again = on.attempts[0], on.attempts[1]
    assert first.action == again.action == "pick" and not first.success and again.success
    assert again.retry_reason == "moved: pick: a cup it may be going for moved during the approach"
    fired = on.perturbations[0]["step"]
    assert fired < first.steps <= fired + 2 * TRACK_EVERY + 1  # stopped at the next looks, not at the end of the pick


def test_a_slipped_cup_is_picked_again_and_put_away():
    off, on = _score(4, "sorting", "slip", recovery=False), _score(4, "sorting", "slip")
    assert not off.completed and on.completed
    assert [a.retry_reason.split(":")[0] for a in on.retries] == ["slip", "slip"]  # its pick, then its place


def test_a_growing_command_takes_in_the_cup_that_appeared():
    off, on = _score(4, "sorting", "add", recovery=False), _score(4, "sorting", "add")  # all the yellow cups
    assert not off.completed and on.completed
    assert on.perturbation_checks[0]["name"] == "added cup put away" and on.perturbation_checks[0]["ok"]
    assert any(a.retry_reason and a.retry_reason.startswith("grow:") for a in on.attempts)
    assert len(on.subtasks) == on.expected_subtasks


def test_a_cup_the_command_does_not_cover_is_left_alone_with_recovery_on():
    on = _score(3, "kitting", "add")
    assert "does not cover" in on.perturbations[0]["detail"]
    assert on.completed and on.perturbation_checks[0] == {"name": "added cup left alone", "ok": True, "reason": None}
    assert not any(a.retry_reason and a.retry_reason.startswith("grow:") for a in on.attempts)


@pytest.mark.parametrize("seed,kind", [(0, "sorting"), (1, "kitting"), (5, "sorting")])
def test_recovery_changes_nothing_where_nothing_goes_wrong(seed, kind):
    off, on = _score(seed, kind, None, recovery=False), _score(seed, kind, None)
    assert off.completed and on.completed and not on.retries
    assert [s.steps for s in off.subtasks] == [s.steps for s in on.subtasks]


def test_a_cup_that_appears_by_the_bin_away_from_the_hand_grows_the_command_and_is_no_missed_place():
    # Scene 23: the added yellow cup appears about 15 cm from where the first place let go,
    # close enough to the red bin's box to look like a cup that place dropped.
    on = _score(23, "sorting", "add")  # put all the yellow cups in the red bin
    assert "the command covers it" in on.perturbations[0]["detail"]
    reasons = [a.retry_reason.split(":")[0] for a in on.retries]
    assert "place" not in reasons and reasons.count("grow") == 2
    assert on.completed and on.perturbation_checks[0]["ok"] and len(on.subtasks) == on.expected_subtasks
