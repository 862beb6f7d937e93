"""Perturbations during a command: the world pushing back (``lcil eval --perturb KIND``).

Each perturbation acts in the simulator, on the scene's objects or on the
actuation, never on what a controller is told: a controller notices only through
its observations. Every one is seeded by the scene, and each firing is logged
(:class:`Event`: when, what, how much) for the outcome.

- ``displace``: while the arm approaches it, the cup a pick goes for slides 3-8 cm.
- ``slip``: during transport the held cup leaves the hand and comes to rest upright
  on a free spot within 10 cm of the point below the hand.
- ``bin``: before a place begins, its bin (with the cups in it) moves 3-8 cm.
- ``add``: during the first place, once the cup is let go, a new cup appears: one the
  command covers where the command can grow ("all the red cups"), otherwise one it
  does not name, which must be left alone (not where the six-slot object table is
  full: logged as skipped).
- ``noise``: Gaussian noise (0.01 rad) on every joint target and a one-step
  actuation delay, throughout.

The hooks are :meth:`Perturber.start` (a sub-task's first observation),
:meth:`Perturber.actuate` (the action on its way to the simulator),
:meth:`Perturber.after_step` and :meth:`Perturber.finish`;
:meth:`Perturber.requirements` says at the end what the perturbation requires of
the outcome (the added cup put away, or left alone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lcil.scene.commands import HOME_XY
from lcil.scene.objects import COLOR_NAMES, CUP_RADIUS, WORKSPACE_X, WORKSPACE_Y
from lcil.scene.sampler import MIN_CUP_BIN_CLEARANCE, MIN_CUP_CUP_DISTANCE, bin_fits, bin_reach, point_to_bin_distance
from lcil.sim import checks

PERTURBATIONS = ("displace", "slip", "bin", "add", "noise")
SHIFT = (0.03, 0.08)  # metres a displaced cup or a moved bin travels
SLIP_RADIUS = 0.10  # a slipped cup lands within this of the point below the hand
JOINT_NOISE = 0.01  # rad, standard deviation on every joint target
SLIDE_STEPS = 4  # control steps a displaced cup takes to slide (a push, not a jump)
TRIES = 400  # candidate spots drawn before a perturbation gives up (logged as skipped)
# Steps into a sub-task when a displace (the approach), a slip (transport) or an add fires.
DISPLACE_AT = (4, 12)
SLIP_AT = (2, 8)  # the first try; a slip waits for a free spot below the hand while the place lasts
ADD_AT = (4, 12)  # the earliest step; an add waits until the place has let go of its cup
LEFT_ALONE = 0.02  # metres an added cup may move and still count as left alone
ADD_BIN_CLEARANCE = 0.07  # metres between an added cup and every bin's outer wall


class PerturbError(ValueError):
    """An unknown perturbation or one the scene cannot take."""


@dataclass
class Event:
    """One firing: the control step it happened at (from the command's start), the sub-task
    it hit, the scene object, and how far it went (m) or its size (rad for noise)."""

    kind: str
    step: int
    subtask: int
    object: int | None
    size: float
    detail: str = ""

    def to_dict(self) -> dict:
        return {"kind": self.kind, "step": self.step, "subtask": self.subtask, "object": self.object,
                "size": round(float(self.size), 4), "detail": self.detail}


@dataclass(frozen=True)
class CommandFacts:
    """What a perturbation needs to know of the command (from its true expansion)."""

    actions: tuple[str, ...]  # "pick" / "place" per sub-task of the true expansion
    grows: bool = False  # a phrase says "all": a cup added that fits it must be put away too
    grow_color: str | None = None  # the colour of the growing phrase (None: any colour)
    named_colors: tuple[str, ...] = ()  # cup colours the command names
    covers_every_cup: bool = False  # "all the cups": no new cup falls outside it
    uncoloured: bool = False  # a phrase names no colour ("two cups"): any cup fits it


def command_facts(command, scene) -> CommandFacts:
    """The facts of a thesis sorting or kitting command (:class:`lcil.scene.commands.Command`)."""
    from lcil.scene.commands import expand

    from lcil.scene.objects import BIN_CAPACITY

    actions = tuple(s.action for s in expand(command, scene))
    every = [p for p in command.cups if p.count is None]
    # It can grow where it names its cups by colour ("all") and its bin has room for one more.
    room = actions.count("place") + 1 <= BIN_CAPACITY
    return CommandFacts(
        actions, grows=bool(every) and room, grow_color=every[0].color if every else None,
        named_colors=tuple(p.color for p in command.cups if p.color),
        covers_every_cup=any(p.count is None and p.color is None for p in command.cups),
        uncoloured=any(p.color is None for p in command.cups),
    )


def spare_color(kind: str, facts: CommandFacts, scene, seed: int) -> str | None:
    """The colour of the cup an ``add`` brings (built into the scene as a spare), else None."""
    if kind != "add":
        return None
    if facts.grows:
        if facts.grow_color:
            return facts.grow_color
        return _rng(seed, kind).choice(sorted({scene.objects[i].color for i in scene.graspables}))
    others = [c for c in COLOR_NAMES if c not in facts.named_colors]
    return str(_rng(seed, kind).choice(others))


def _rng(seed: int, kind: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), 16, PERTURBATIONS.index(kind)]))


@dataclass
class Perturber:
    """One perturbation of one command, fired into a :class:`~lcil.sim.table_top.TableTop`."""

    kind: str
    seed: int
    facts: CommandFacts
    events: list[Event] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.kind not in PERTURBATIONS:
            raise PerturbError(f"unknown perturbation {self.kind!r}; choose from {', '.join(PERTURBATIONS)}")
        self.rng = _rng(self.seed, self.kind)
        picks = [i for i, a in enumerate(self.facts.actions) if a == "pick"]
        places = [i for i, a in enumerate(self.facts.actions) if a == "place"]
        needs = {"displace": ("pick", picks), "slip": ("place", places), "bin": ("place", places)}
        if self.kind in needs and not needs[self.kind][1]:
            raise PerturbError(f"'{self.kind}' acts during a {needs[self.kind][0]}, and there is none to perturb here")
        # Which sub-task (by its position in the true expansion) and at which of its steps.
        if self.kind == "displace":
            self.target, self.at = int(self.rng.choice(picks)), int(self.rng.integers(*DISPLACE_AT))
        elif self.kind == "slip":
            self.target, self.at = int(self.rng.choice(places)), int(self.rng.integers(*SLIP_AT))
        elif self.kind == "bin":
            self.target, self.at = int(self.rng.choice(places)), 0
        elif self.kind == "add":  # the first place; a lone pick (one sub-task) itself
            self.target, self.at = (places or [0])[0], int(self.rng.integers(*ADD_AT))
        else:
            self.target, self.at = -1, 0
        self.fired = self.kind == "noise"  # noise acts throughout, nothing waits for it
        self.subtask = -1  # sub-tasks started so far, minus one
        self.subtask_step = 0
        self.step = 0
        self.added: int | None = None  # the added cup's scene index
        self.added_at: np.ndarray | None = None
        self._slide: list[tuple[int, np.ndarray]] = []
        self._words: str | None = None
        self._delayed: np.ndarray | None = None
        if self.kind == "noise":
            self.events.append(Event("noise", 0, 0, None, JOINT_NOISE, "Gaussian joint-target noise + one-step delay"))

    # -- hooks ---------------------------------------------------------------------------

    def start(self, subtask, sim) -> None:
        """A sub-task begins (its first observation is about to be taken)."""
        if not self.fired and self.subtask == self.target:
            self._skip("the sub-task ended before it could fire")
        self.subtask += 1
        self.subtask_step = 0
        if subtask.action == "pick":
            self._words = _color(subtask)  # the colour the pick names (None: any cup)
        if self.kind == "bin" and not self.fired and self.subtask == self.target and subtask.action == "place":
            self._move_bin(subtask, sim)

    def actuate(self, action: np.ndarray, sim) -> np.ndarray:
        """The action the simulator executes: with noise, the previous step's, jittered."""
        if self.kind != "noise":
            return action
        action = np.asarray(action, dtype=np.float32)
        executed = sim.command if self._delayed is None else self._delayed
        self._delayed = action.copy()
        out = np.array(executed, dtype=np.float32)
        out[:7] += self.rng.normal(0.0, JOINT_NOISE, 7).astype(np.float32)
        return out

    def after_step(self, sim) -> None:
        self.step += 1
        self.subtask_step += 1
        if self._slide:
            cup, xy = self._slide.pop(0)
            sim.move_cup(cup, *xy)
        if self.fired or self.subtask != self.target or self.subtask_step < self.at:
            return
        if self.subtask_step > self.at and self.kind not in ("slip", "add"):
            return
        if self.kind == "displace":
            self._displace(sim)
        elif self.kind == "slip":
            self._slip(sim)
        elif self.kind == "add":
            self._add(sim)

    def finish(self) -> None:
        """The command is over: a perturbation that never fired says so."""
        if not self.fired:
            self._skip(f"the command ended before sub-task {self.target} reached step {self.at}")

    def requirements(self, sim) -> list[dict]:
        """What the perturbation requires of the end state: [{name, ok, reason}]."""
        if self.kind != "add" or self.added is None:
            return []
        if self.facts.grows:
            ok = any(checks.cup_in_bin(sim, self.added, b) for b in sim.scene.bins)
            return [{"name": "added cup put away", "ok": bool(ok),
                     "reason": None if ok else "add: the cup that appeared mid-command is not in a bin at the end"}]
        moved = float(np.linalg.norm(sim.object_state(self.added).position[:2] - self.added_at[:2]))
        ok = moved <= LEFT_ALONE
        return [{"name": "added cup left alone", "ok": bool(ok),
                 "reason": None if ok else f"add: the cup the command does not cover was moved {moved:.3f} m"}]

    # -- the perturbations -----------------------------------------------------------------

    def _log(self, obj: int | None, size: float, detail: str) -> None:
        self.fired = True
        self.events.append(Event(self.kind, self.step, self.subtask, obj, size, detail))

    def _skip(self, why: str) -> None:
        self.fired = True
        self.events.append(Event(self.kind, self.step, self.subtask, None, 0.0, f"skipped: {why}"))

    def _displace(self, sim) -> None:
        held = checks.held_cup(sim)
        fits = [c for c in checks.fitting_objects(sim, "cup", self._words) if c != held]
        if not fits:
            return self._skip("no free cup fits the pick")
        cup = fits[0]  # the one the pick goes for: nearest the gripper's home, as the runner chooses
        start = sim.object_state(cup).position[:2].copy()
        spot = self._spot(sim, lambda: start + _polar(self.rng, *SHIFT), exclude={cup})
        if spot is None:
            return self._skip(f"no free spot 3-8 cm from cup {cup}")
        path = [start + (spot - start) * (k / SLIDE_STEPS) for k in range(1, SLIDE_STEPS + 1)]
        sim.move_cup(cup, *path[0])
        self._slide = [(cup, p) for p in path[1:]]
        self._log(cup, float(np.linalg.norm(spot - start)), f"cup {cup} slid to {np.round(spot, 3).tolist()}")

    def _slip(self, sim) -> None:
        cup = checks.held_cup(sim)
        if cup is None:
            return  # not (or no longer) held: try again on the next step
        below = sim.tcp_position()[:2]
        spot = self._spot(sim, lambda: below + _polar(self.rng, 0.0, SLIP_RADIUS), exclude={cup})
        if spot is None:
            return  # over a bin or crowded: try again on the next step
        sim.move_cup(cup, *spot)
        self._log(cup, float(np.linalg.norm(spot - below)), f"cup {cup} left the hand, landed at {np.round(spot, 3).tolist()}")

    def _move_bin(self, subtask, sim) -> None:
        bins = checks.fitting_objects(sim, "bin", _color(subtask))
        if not bins:
            return self._skip("no bin fits the place")
        b = bins[0]
        spec = sim.scene.objects[b]
        held = checks.held_cup(sim)
        for _ in range(TRIES):
            d = _polar(self.rng, *SHIFT)
            if self._bin_fits(sim, b, spec.x + d[0], spec.y + d[1], held):
                sim.move_bin(b, float(d[0]), float(d[1]))
                return self._log(b, float(np.linalg.norm(d)), f"bin {b} moved by {np.round(d, 3).tolist()}")
        self._skip(f"no free spot 3-8 cm from bin {b}")

    def _add(self, sim) -> None:
        from lcil.scene.sampler import MAX_OBJECTS

        if checks.held_cup(sim) is not None:
            return  # the place has not let go yet: try again on the next step
        if len(sim.free_objects()) >= MAX_OBJECTS:
            return self._skip(f"the scene holds {MAX_OBJECTS} objects already, the most a scene holds")
        if not self.facts.grows and self.facts.covers_every_cup:
            return self._skip("the command covers every cup and its bin has no room for one more")
        color = spare_color("add", self.facts, sim.scene, self.seed)
        far = 0.0
        if not self.facts.grows and self.facts.uncoloured:
            # "one cup" fits any cup: put the new one beyond those the command still wants,
            # so that leaving it alone is what choosing the nearest cup does.
            far = max((_home_distance(sim.object_state(c).position) for c in sim.scene.graspables), default=0.0)
        bins = [sim.scene.objects[b] for b in sim.scene.bins]
        # Not right by a bin, where it would look like a cup a place dropped.
        spot = self._spot(sim, lambda: _uniform_table(self.rng), exclude=set(), clear_of_arm=True,
                          accept=lambda p: _home_distance(p) >= far and all(point_to_bin_distance(p[0], p[1], b) > ADD_BIN_CLEARANCE for b in bins))
        if spot is None:
            return self._skip("no free spot for a new cup")
        self.added = sim.add_cup(color, *spot)
        self.added_at = sim.object_state(self.added).position.copy()
        self._log(self.added, 0.0, f"a new {color} cup appeared at {np.round(spot, 3).tolist()}"
                  + (" (the command covers it)" if self.facts.grows else " (the command does not cover it)"))

    # -- free spots --------------------------------------------------------------------------

    def _spot(self, sim, draw, exclude: set[int], clear_of_arm: bool = False, accept=None) -> np.ndarray | None:
        held = checks.held_cup(sim)
        for _ in range(TRIES):
            p = np.asarray(draw(), dtype=float)
            if accept is not None and not accept(p):
                continue
            if self._cup_fits(sim, p, exclude | ({held} if held is not None else set()), clear_of_arm):
                return p
        return None

    @staticmethod
    def _cup_fits(sim, p: np.ndarray, exclude: set[int], clear_of_arm: bool) -> bool:
        x, y = float(p[0]), float(p[1])
        if not (WORKSPACE_X[0] + CUP_RADIUS <= x <= WORKSPACE_X[1] - CUP_RADIUS):
            return False
        if not (WORKSPACE_Y[0] + CUP_RADIUS <= y <= WORKSPACE_Y[1] - CUP_RADIUS):
            return False
        for i in sim.scene.graspables:
            if i in exclude:
                continue
            q = sim.object_state(i).position
            if math.hypot(q[0] - x, q[1] - y) < MIN_CUP_CUP_DISTANCE:
                return False
        for b in sim.scene.bins:
            if point_to_bin_distance(x, y, sim.scene.objects[b]) < MIN_CUP_BIN_CLEARANCE:
                return False
        if clear_of_arm:
            tcp = sim.tcp_position()
            if math.hypot(tcp[0] - x, tcp[1] - y) < MIN_CUP_CUP_DISTANCE:
                return False
        return True

    @staticmethod
    def _bin_fits(sim, b: int, x: float, y: float, held: int | None) -> bool:
        """The sampler's own rules: inside the workspace, clear of the other bins and of the
        cups outside this one."""
        from dataclasses import replace

        spec = replace(sim.scene.objects[b], x=x, y=y)
        reach = bin_reach(spec.yaw)
        if not (WORKSPACE_X[0] + reach <= x <= WORKSPACE_X[1] - reach and WORKSPACE_Y[0] + reach <= y <= WORKSPACE_Y[1] - reach):
            return False
        for i in sim.scene.graspables:
            if i == held or checks.cup_within_bin(sim, i, b):
                continue
            q = sim.object_state(i).position
            if point_to_bin_distance(q[0], q[1], spec) < MIN_CUP_BIN_CLEARANCE:
                return False
        return bin_fits(spec, [sim.scene.objects[o] for o in sim.scene.bins if o != b])


def _color(subtask) -> str | None:
    """The colour a sub-task's words name: the runner's steps carry it, the recorder's
    sub-tasks in their object phrase."""
    return subtask.color if hasattr(subtask, "color") else subtask.phrase.color


def _polar(rng: np.random.Generator, lo: float, hi: float) -> np.ndarray:
    r = float(rng.uniform(lo, hi))
    a = float(rng.uniform(0, 2 * math.pi))
    return np.array([r * math.cos(a), r * math.sin(a)])


def _uniform_table(rng: np.random.Generator) -> np.ndarray:
    return np.array([rng.uniform(*WORKSPACE_X), rng.uniform(*WORKSPACE_Y)])


def _home_distance(p) -> float:
    return math.hypot(float(p[0]) - HOME_XY[0], float(p[1]) - HOME_XY[1])


