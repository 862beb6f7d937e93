"""The scorer on scripted bad rollouts in the real simulator: each mistake gets its verdict.

Every headline figure comes from :class:`lcil.evaluation.scoring.Scorer`; the expert
only ever shows it success, so here a scripted controller makes one mistake per
command, through the same runner, FSM and checks a policy goes through.
"""

from __future__ import annotations

import math

from lcil.evaluation.metrics import blame, summarize
from lcil.evaluation.scoring import score_command
from lcil.scene.objects import BIN_INNER_HALF, ObjectSpec, SceneSpec
from lcil.sim.expert import (
    APPROACH_Z,
    CARRY_Z,
    CLOSED,
    GRASP_Z,
    OPEN,
    PLACE_Z,
    RELEASE,
    ScriptedExpert,
    Waypoint,
    natural_yaw,
    pick_waypoints,
    place_waypoints,
)
from lcil.sim.table_top import HOME_TCP, HOME_YAW

RED, BLUE, BIN = 0, 1, 2
BIN_X, BIN_Y = 0.58, 0.05
SCENE = SceneSpec(
    (ObjectSpec("cup", "red", 0.40, 0.20), ObjectSpec("cup", "blue", 0.40, -0.20), ObjectSpec("bin", "green", BIN_X, BIN_Y)),
    seed=0,
    split="eval",
)
COMMAND = "put the red cup in the green bin"


class ScriptedMistakes:
    """A controller that follows one waypoint table per sub-task, made from the sim's state."""

    def __init__(self, sim, tables):
        self.sim, self.tables, self.expert = sim, list(tables), ScriptedExpert(sim)
        self.actions, self.t = None, 0

    def start(self, subtask, observation):
        self.actions = self.expert.plan_waypoints(self.tables.pop(0)(self.sim)).actions
        self.t = 0

    def act(self, observation):
        a = self.actions[min(self.t, len(self.actions) - 1)]
        self.t += 1
        return a

    @property
    def phase(self):
        return min(1.0, self.t / len(self.actions))


def pick_cup(index):
    return lambda sim: pick_waypoints(*(float(v) for v in sim.object_state(index).position[:2]))


def pick_air(x, y):
    return lambda sim: pick_waypoints(x, y)


def place_as_the_expert(sim):
    b = sim.scene.objects[BIN]
    x, y = b.bin_slot_xy(sim.free_slot(BIN))
    return place_waypoints(x, y, math.atan2(y - b.y, x - b.x))


def release_at(x, y, z):
    """Carry to (x, y), lower to tool height z, open, back out and home."""
    yaw = natural_yaw(x, y)
    return lambda sim: [
        Waypoint((x, y, CARRY_Z), yaw, CLOSED),
        Waypoint((x, y, z), yaw, CLOSED, seconds=1.0),
        Waypoint((x, y, z), yaw, RELEASE, seconds=0.4),
        Waypoint((x, y, APPROACH_Z + 0.1), yaw, RELEASE, seconds=0.6),
        Waypoint(tuple(HOME_TCP), HOME_YAW, OPEN),
    ]


def run(*tables):
    return score_command(SCENE, COMMAND, lambda sim: ScriptedMistakes(sim, tables))


def verdicts(outcome):
    return [(s.action, s.success, s.success_strict) for s in outcome.subtasks]


def test_the_expert_oracle_completes_the_scene():
    o = score_command(SCENE, COMMAND, "expert")
    assert o.completed and o.failure is None
    assert verdicts(o) == [("pick", True, None), ("place", True, True)]


def test_picking_the_wrong_cup_fails_the_pick():
    o = run(pick_cup(BLUE), place_as_the_expert)
    assert verdicts(o) == [("pick", False, None), ("place", True, True)]  # the blue cup did land in the bin
    assert o.subtasks[0].reason == "pick: lifted the blue cup, which the words do not fit"
    assert o.failure == "control: pick: lifted the blue cup, which the words do not fit"
    assert not o.completed and not o.completed_lenient
    assert blame(o) == "control: pick"
    c = summarize([o])["overall"]["counts"]
    assert (c["pick_ok"], c["place_ok"], c["place_strict_ok"], c["pairs_ok"], c["completed"]) == (0, 1, 1, 0, 0)


def test_a_release_outside_every_bin_fails_both_places():
    o = run(pick_cup(RED), release_at(0.36, 0.0, PLACE_Z))
    assert verdicts(o) == [("pick", True, None), ("place", False, False)]
    assert o.subtasks[1].reason.startswith("place: the cup is not standing in the bin at the end (at [0.36")
    assert blame(o) == "control: place (cup not in the bin at the end)"
    c = summarize([o])["overall"]["counts"]
    assert (c["pick_ok"], c["place_ok"], c["place_strict_ok"], c["completed"], c["completed_lenient"]) == (1, 0, 0, 0, 0)


def test_a_cup_that_tips_over_the_right_bin_passes_the_thesis_place_only():
    # Released over the bin's inner wall edge, 6 cm higher than the expert lets go:
    # the gripper is over the bin (the thesis's place), the cup lands on the wall and
    # falls over.
    o = run(pick_cup(RED), release_at(BIN_X + BIN_INNER_HALF - 0.010, BIN_Y, GRASP_Z + 0.058))
    assert verdicts(o) == [("pick", True, None), ("place", True, False)]
    assert o.completed_lenient and not o.completed
    assert "not standing in the bin at the end" in o.subtasks[1].reason
    c = summarize([o])["overall"]
    assert (c["place"], c["place_strict"], c["task_completion"], c["task_completion_lenient"]) == (1.0, 0.0, 0.0, 1.0)


def test_a_cup_dropped_in_transit_fails_the_place():
    o = run(pick_cup(RED), release_at(0.45, 0.12, CARRY_Z))  # opens at carry height, short of the bin
    assert verdicts(o) == [("pick", True, None), ("place", False, False)]
    assert o.subtasks[1].reason.startswith("place: the cup is not standing in the bin at the end (at [0.45")
    c = summarize([o])["overall"]["counts"]
    assert (c["pick_ok"], c["place_ok"], c["pairs_ok"], c["pairs_strict_ok"]) == (1, 0, 0, 0)


def test_a_pick_that_lifts_nothing_ends_the_command():
    o = run(pick_air(0.40, 0.32), place_as_the_expert)  # 12 cm beside the red cup
    assert verdicts(o) == [("pick", False, None)]  # the FSM stops: no place is attempted
    assert o.subtasks[0].reason == "pick: the gripper closed on nothing"
    assert o.failure == "control: pick: the gripper closed on nothing"
    c = summarize([o])["overall"]["counts"]
    assert (c["pick_attempted"], c["pick_ok"], c.get("place_attempted", 0), c["required_subtasks"]) == (1, 0, 0, 2)


def test_the_oracles_target_never_reaches_a_controller():
    """The run step a controller sees carries the words only (the oracle resolves its own target)."""
    seen = []

    class Watch(ScriptedMistakes):
        def start(self, subtask, observation):
            seen.append(subtask)
            super().start(subtask, observation)

    score_command(SCENE, COMMAND, lambda sim: Watch(sim, [pick_cup(RED), place_as_the_expert]))
    assert [(s.action, s.type, s.color, s.text) for s in seen] == [
        ("pick", "cup", "red", "pick up the red cup"),
        ("place", "bin", "green", "place it in the green bin"),
    ]
    assert all(not hasattr(s, "target") and not hasattr(s, "target_in_scene") for s in seen)


def test_the_release_offset_is_the_hands_distance_to_the_free_slot():
    """Each place records how far from the expert's slot the cup was let go, and the
    metrics summarise it (the precision a 12.5 mm margin asks of a policy)."""
    expert = score_command(SCENE, COMMAND, "expert")
    assert expert.subtasks[1].release_offset_mm < 2.0
    b = SCENE.objects[BIN]
    sx, sy = min((b.bin_slot_xy(k) for k in range(4)), key=lambda p: math.hypot(*p))  # an empty bin: nearest the base
    x, y = BIN_X + BIN_INNER_HALF - 0.010, BIN_Y
    o = run(pick_cup(RED), release_at(x, y, GRASP_Z + 0.058))
    assert o.subtasks[0].release_offset_mm is None  # a pick lets nothing go
    assert abs(o.subtasks[1].release_offset_mm - 1000 * math.hypot(x - sx, y - sy)) < 3.0
    spread = summarize([expert, o])["overall"]["release_offset_mm"]
    assert spread["n"] == 2 and spread["max"] == o.subtasks[1].release_offset_mm


TWO_CUPS = "put one red cup and one blue cup in the green bin"


def sweep_through(cup, then):
    """Lower the closed hand beside a standing cup, sweep it through the cup's top, then
    go on with ``then`` (a pick): knocks the cup over."""

    def table(sim):
        x, y, _ = (float(v) for v in sim.object_state(cup).position)
        yaw = natural_yaw(x, y)
        return [
            Waypoint((x - 0.07, y, APPROACH_Z), yaw, CLOSED),
            Waypoint((x - 0.07, y, GRASP_Z), yaw, CLOSED),
            Waypoint((x + 0.07, y, GRASP_Z), yaw, CLOSED, seconds=0.5),
            Waypoint((x + 0.07, y, APPROACH_Z), yaw, OPEN),
        ] + then(sim)

    return table


def test_each_lost_place_says_when_its_cup_stopped_standing():
    """A cup set down over the bin's wall never stands in it (release); one that stood
    and was swept over by the next pick is blamed on that pick, with the hand beside it;
    cups that stand at the end carry no fall."""
    o = run(pick_cup(RED), release_at(BIN_X + BIN_INNER_HALF - 0.010, BIN_Y, GRASP_Z + 0.058))
    assert o.subtasks[1].fell == "release"
    assert o.subtasks[1].reason.endswith("never stood in the bin after its release")

    knocked = score_command(
        SCENE, TWO_CUPS,
        lambda sim: ScriptedMistakes(sim, [pick_cup(RED), place_as_the_expert, sweep_through(RED, pick_cup(BLUE)), place_as_the_expert]),
    )
    red = knocked.subtasks[1]
    assert [s.success for s in knocked.subtasks] == [True, True, True, True]  # every thesis verdict passes
    assert (red.success_strict, red.fell) == (False, "pick")
    assert red.fell_detail.startswith("knocked over during pick 'pick up the blue cup' at its step ")
    assert red.reason.endswith(red.fell_detail)
    hand_mm = int(red.fell_detail.split("the hand ")[1].split(" mm")[0])
    assert hand_mm < 80  # the pads were at the cup when it went
    falls = summarize([o, knocked])["overall"]["place_falls"]
    assert falls["pick"] == 1 and falls["release"] == 1 + (knocked.subtasks[3].fell == "release")

    expert = score_command(SCENE, TWO_CUPS, "expert")
    assert expert.completed and all(s.fell is None for s in expert.subtasks)
    assert summarize([expert])["overall"]["place_falls"] == {}
    # The second pick starts with the red cup in the bin: the detector read the bin's
    # next free slot as the expert then used it.
    ((error,),) = expert.pick_start_slot_errors
    assert error < 0.003
    assert summarize([expert])["overall"]["slot_reading_pick_start"] == 1.0
