"""The scripted expert: pick and place sub-tasks as readable waypoint tables.

The expert has privileged access to the simulator (object poses, free bin slots).
Each waypoint is a gripper pose (tcp position, closing-axis yaw) and gripper
opening; segments between waypoints follow minimum-jerk profiles in Cartesian
space, converted to joint targets by inverse kinematics at the control rate.
Whether a sub-task succeeded is :mod:`lcil.sim.checks`' to say, not the expert's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from lcil.scene.objects import CUP_RADIUS, Shape
from lcil.scene.robot import (  # the grasp geometry is plain data; re-exported here for the expert's callers
    MAX_OPENING,
    VELOCITY_LIMIT,
    block_grasp_yaw,
    closest_equivalent_yaw,
    natural_yaw,
)
from lcil.sim.ik import IKError, gripper_down
from lcil.sim.table_top import HOME_TCP, HOME_YAW, TableTop

# Heights of the tool centre point (the Panda's TCP, between the fingertips), metres
# above the table. The Panda's finger pads are 3 cm thick and reach from 0.9 cm below
# the TCP to 3.5 cm above it: lower down they would land on a bin's walls (4 cm) when
# placing into a corner slot, so the hand holds a cup by its top 2.2 cm.
GRASP_Z = 0.052  # pads span 4.3-8.7 cm: above bin walls, over a 6.5 cm cup's rim; the hand's body 3 cm above it
PLACE_Z = GRASP_Z + 0.005  # release the cup 5 mm above the table
APPROACH_Z = 0.14  # pad bottoms 13 cm up: above every cup rim and bin wall
CARRY_Z = 0.17  # a held cup's bottom 14 cm up

# Gripper widths between the fingers, metres.
OPEN = MAX_OPENING  # the hand's full 80 mm stroke: 1.5 cm clearance each side of a 5 cm cup
RELEASE = 0.065  # just loose: a wider opening would hit cups in neighbouring slots
CLOSED = 0.0  # the commanded closure; the pads stop on the cup at ~5 cm

CRUISE_SPEED = 0.35  # m/s, mean tcp speed on long moves
TURN_SPEED = 1.5  # rad/s, mean wrist speed
MIN_MOVE_SECONDS = 0.6
SPEED_MARGIN = 0.9  # planned joint speeds stay below 90 % of the Panda's limits

# The Panda hand's finger pads (the model's collision boxes) and the room a pick keeps
# between them and a neighbouring cup.
PAD_THICKNESS = 0.03  # along the closing axis
PAD_HALF_WIDTH = 0.012  # across it
PAD_CLEARANCE = 0.005


@dataclass(frozen=True)
class Waypoint:
    """Where the gripper should be at the end of a segment.

    ``seconds`` None: the segment lasts as long as the move needs at cruise speed.
    """

    xyz: tuple[float, float, float]
    yaw: float
    gripper: float
    seconds: float | None = None


@dataclass
class Plan:
    """Joint-space actions for one sub-task, one per control step."""

    actions: np.ndarray  # (T, 8): 7 joint targets + gripper opening
    waypoints: list[Waypoint]


class ExpertError(RuntimeError):
    """The expert cannot plan the sub-task (unreachable pose, no free slot)."""


class Targeted(Protocol):
    """A sub-task as the expert needs it (a :class:`~lcil.scene.commands.SubTask` is one)."""

    action: str  # "pick" | "place"
    target: int  # index into the scene's objects


@dataclass(frozen=True)
class ExpertStep:
    """The least a sub-task can be: an action on one scene object."""

    action: str
    target: int


# The open hand leaves 1.5 cm each side of what it closes on, at most its full stroke:
# the thesis's 5 cm cup gets the whole 8 cm, a narrow block less, so its pads reach
# less far towards a neighbour.
OPEN_CLEARANCE = 0.015


def pick_opening(shape: Shape) -> float:
    """How wide the hand opens to come down around an object of ``shape``."""
    return min(OPEN, shape.width + 2 * OPEN_CLEARANCE)


def pick_waypoints(x: float, y: float, yaw: float | None = None, opening: float = OPEN) -> list[Waypoint]:
    yaw = natural_yaw(x, y) if yaw is None else yaw
    return [
        Waypoint((x, y, APPROACH_Z), yaw, opening),  # over the object, open
        Waypoint((x, y, GRASP_Z), yaw, opening, seconds=1.0),  # descend around it
        Waypoint((x, y, GRASP_Z), yaw, CLOSED, seconds=0.6),  # close on the wall
        Waypoint((x, y, CARRY_Z), yaw, CLOSED, seconds=1.0),  # lift clear of everything
    ]


def grasp_yaw(x: float, y: float, neighbours: list, radii: list | None = None, opening: float = OPEN) -> float:
    """The closing axis for a round object at (x, y): the wrist's natural yaw, unless the
    open hand's pads would come down on a neighbour (its centre, and the radius of a
    circle round its footprint: a cup's by default); then the yaw (within 60 degrees
    of it, the hand being symmetric under a half turn) that keeps them farthest away.

    The Panda's open pads reach 7 cm from the cup's axis along the closing axis (4 cm
    half stroke + 3 cm pad), more than the 6.5 cm to the wall of a neighbour 9 cm away.
    """
    natural = natural_yaw(x, y)
    if not neighbours:
        return natural
    centre = np.array([x, y])
    offsets = np.asarray(neighbours, dtype=float).reshape(-1, 2) - centre
    reach = np.full(len(offsets), CUP_RADIUS) if radii is None else np.asarray(radii, dtype=float)

    def clearance(yaw: float) -> float:
        axis, across = np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])
        along = np.abs(offsets @ axis)
        side = np.abs(offsets @ across)
        # Distance from each neighbour's axis to the nearest pad (a rectangle along the axis).
        dx = np.maximum(0.0, np.maximum(opening / 2 - along, along - (opening / 2 + PAD_THICKNESS)))
        dy = np.maximum(0.0, side - PAD_HALF_WIDTH)
        return float(np.min(np.hypot(dx, dy) - reach))

    if clearance(natural) >= PAD_CLEARANCE:
        return natural
    candidates = [natural + math.radians(d) for d in range(-60, 61, 5)]
    return max(candidates, key=lambda yaw: (round(clearance(yaw), 3), -abs(yaw - natural)))


def place_waypoints(x: float, y: float, slot_yaw: float) -> list[Waypoint]:
    yaw = closest_equivalent_yaw(slot_yaw, natural_yaw(x, y))
    return [
        Waypoint((x, y, CARRY_Z), yaw, CLOSED),  # carry over the free slot
        Waypoint((x, y, PLACE_Z), yaw, CLOSED, seconds=1.0),  # lower into the bin
        Waypoint((x, y, PLACE_Z), yaw, RELEASE, seconds=0.4),  # let go
        Waypoint((x, y, APPROACH_Z), yaw, RELEASE, seconds=0.6),  # back out of the bin
        Waypoint(tuple(HOME_TCP), HOME_YAW, OPEN),  # home: out of the camera's way
    ]


class ScriptedExpert:
    """Plans sub-tasks on a :class:`TableTop` from the simulator's ground truth."""

    def __init__(self, sim: TableTop):
        self.sim = sim

    def plan(self, subtask: Targeted) -> Plan:
        """Joint actions for a pick of cup ``subtask.target`` or a place into bin ``subtask.target``."""
        if subtask.action == "pick":
            return self._plan_pick(subtask.target)
        if subtask.action == "place":
            return self._plan_place(subtask.target)
        raise ValueError(f"unknown sub-task action {subtask.action!r}; expected 'pick' or 'place'")

    def _plan_pick(self, cup: int) -> Plan:
        state = self.sim.object_state(cup)
        x, y = float(state.position[0]), float(state.position[1])
        shape = state.spec.shape
        opening = pick_opening(shape)
        if shape.round:
            others = [(o.position[:2], o.spec.shape.radius) for i, o in self.sim.free_objects() if i != cup and o.spec.graspable]
            yaw = grasp_yaw(x, y, [p for p, _ in others], [r for _, r in others], opening)
        else:  # the block's own yaw, as it lies now (a push may have turned it)
            yaw = block_grasp_yaw(x, y, math.atan2(state.xmat[1, 0], state.xmat[0, 0]))
        return self.plan_waypoints(pick_waypoints(x, y, yaw, opening))

    def _plan_place(self, bin_index: int) -> Plan:
        slot = self.sim.free_slot(bin_index)
        b = self.sim.scene.objects[bin_index]
        if slot is None:
            raise ExpertError(f"the {b.label} has no free slot")
        x, y = b.bin_slot_xy(slot)
        # Close along the diagonal through the bin centre: both pads then face open
        # space (the bin's middle and its corner), never a neighbouring slot's cup.
        slot_yaw = math.atan2(y - b.y, x - b.x)
        return self.plan_waypoints(place_waypoints(x, y, slot_yaw))

    def plan_waypoints(self, waypoints: list[Waypoint]) -> Plan:
        """Joint actions through ``waypoints`` from the robot's current state."""
        sim = self.sim
        q = sim.state()[:7].astype(float)
        pos = sim.tcp_position()
        yaw = self._current_yaw()
        grip = float(sim.command[7])
        actions = []
        for wp in waypoints:
            target = np.array(wp.xyz)
            # The same closing-axis direction as the waypoint's, reached the short way round.
            wp = replace(wp, yaw=yaw + math.remainder(wp.yaw - yaw, 2 * math.pi))
            seconds = wp.seconds
            if seconds is None:
                seconds = max(
                    MIN_MOVE_SECONDS,
                    np.linalg.norm(target - pos) / CRUISE_SPEED,
                    abs(wp.yaw - yaw) / TURN_SPEED,
                )
            for _ in range(4):  # stretch a segment whose joint speeds exceed the datasheet's
                segment = self._segment(q, pos, yaw, grip, wp, seconds, high=min(pos[2], target[2]) >= APPROACH_Z - 1e-6)
                qs = np.vstack([q, segment[:, :7]])
                speed = np.abs(np.diff(qs, axis=0)).max(axis=0) * sim.fps
                over = float(np.max(speed / (SPEED_MARGIN * VELOCITY_LIMIT)))
                if over <= 1.0:
                    break
                seconds *= 1.05 * over  # a little more: the steps are whole control periods
            else:
                raise ExpertError(f"no timing keeps the joints within their speed limits on the way to {np.round(target, 3)}")
            actions.extend(segment)
            q = segment[-1, :7]
            pos, yaw, grip = target, wp.yaw, wp.gripper
        return Plan(np.asarray(actions, dtype=np.float32), waypoints)

    def _segment(self, q, pos, yaw, grip, wp: Waypoint, seconds: float, high: bool = False) -> np.ndarray:
        """(steps, 8) actions along a minimum-jerk Cartesian segment, by IK at each control step.

        A ``high`` segment (both ends above every rim and wall) whose straight line the
        arm cannot follow (it passes too close to the base, where the elbow runs out of
        range) is flown in joint space instead: nothing is in the way up there.
        """
        target = np.array(wp.xyz)
        steps = max(1, int(round(seconds * self.sim.fps)))
        out = np.empty((steps, 8))
        q0 = q
        for k in range(1, steps + 1):
            s = _min_jerk(k / steps)
            p = pos + s * (target - pos)
            try:
                q = self.sim.ik.solve(p, gripper_down(yaw + s * (wp.yaw - yaw)), q)
            except IKError as exc:
                if high:
                    return self._joint_segment(q0, grip, wp, steps)
                raise ExpertError(f"unreachable gripper pose {np.round(p, 3)}: {exc}") from exc
            out[k - 1, :7] = q
            out[k - 1, 7] = grip + s * (wp.gripper - grip)
        return out

    def _joint_segment(self, q, grip, wp: Waypoint, steps: int) -> np.ndarray:
        """Minimum-jerk interpolation in joint space to the waypoint's IK solution."""
        rot = gripper_down(wp.yaw)
        try:
            end = self.sim.ik.solve(np.array(wp.xyz), rot, q)
        except IKError:
            try:
                end = self.sim.ik.solve(np.array(wp.xyz), rot, self.sim.ik.rest)
            except IKError as exc:
                raise ExpertError(f"unreachable gripper pose {np.round(wp.xyz, 3)}: {exc}") from exc
        s = np.array([_min_jerk(k / steps) for k in range(1, steps + 1)])[:, None]
        return np.hstack([q + s * (end - q), grip + s * (wp.gripper - grip)])

    def _current_yaw(self) -> float:
        _, rot = self.sim.ik.forward(self.sim.state()[:7].astype(float))
        closing_axis = rot[:, 1]
        return math.atan2(closing_axis[1], closing_axis[0])


def _min_jerk(s: float) -> float:
    return s * s * s * (10 - 15 * s + 6 * s * s)
