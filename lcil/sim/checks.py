"""Every physical success predicate, in one place: recorder, runner, scorer and env judge alike.

Each check reads the simulator's ground truth (a :class:`~lcil.sim.table_top.TableTop`)
and returns a verdict; the ``*_failure`` checks return None on success, else the
reason as a sentence. Thresholds carry their reasons here, so that "the cup is
in the bin" means the same thing in a recorded dataset and in an evaluation.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from lcil.scene.commands import HOME_XY
from lcil.scene.objects import CUP_HEIGHT, GRASPABLE_TYPES
from lcil.scene.sampler import point_to_bin_distance

if TYPE_CHECKING:
    from lcil.sim.table_top import TableTop

LIFT_CLEARANCE = 0.04  # a picked cup's bottom at least this high above the table
UPRIGHT_TILT_DEG = 15.0  # a cup tilted more than this is lying, not standing
RESTING_HEIGHT = 0.01  # metres: a standing cup's bottom is on the table, not on a wall or a cup
PUT_DOWN_HEIGHT = 0.2 * CUP_HEIGHT  # below this, a released cup has been set down (every graspable stands >= 6 cm)


def cup_within_bin(sim: TableTop, cup: int, bin_index: int) -> bool:
    """Seen from above, the graspable's centre is inside the bin's walls (half its
    narrow half-width in)."""
    c = sim.object_state(cup).position
    b = sim.scene.objects[bin_index]
    dx, dy = c[0] - b.x, c[1] - b.y
    cos, sin = math.cos(b.yaw), math.sin(b.yaw)
    lx, ly = cos * dx + sin * dy, -sin * dx + cos * dy
    return bool(max(abs(lx), abs(ly)) < b.shape.inner_half - 0.25 * sim.scene.objects[cup].shape.width)


def cup_in_bin(sim: TableTop, cup: int, bin_index: int) -> bool:
    """The cup stands upright on the table, inside the bin's walls."""
    c = sim.object_state(cup)
    upright = c.xmat[2, 2] > math.cos(math.radians(UPRIGHT_TILT_DEG))
    resting = c.position[2] < RESTING_HEIGHT
    return bool(cup_within_bin(sim, cup, bin_index) and upright and resting)


def pick_failure(sim: TableTop, cup: int) -> str | None:
    """A pick succeeded when the cup is held between both pads, clear of the table."""
    c = sim.object_state(cup)
    if c.position[2] < LIFT_CLEARANCE:
        return f"pick: the {c.spec.label} was not lifted (bottom {c.position[2]:.3f} m above the table)"
    if len(sim.cup_touches_pads(cup)) != 2:
        return f"pick: the {c.spec.label} is not held between both pads"
    return None


def place_failure(sim: TableTop, cup: int, bin_index: int) -> str | None:
    """A place succeeded when the cup stands inside the bin, released."""
    c = sim.object_state(cup)
    b = sim.scene.objects[bin_index]
    if sim.cup_touches_pads(cup):
        return f"place: the {c.spec.label} is still in the gripper"
    if not cup_in_bin(sim, cup, bin_index):
        return f"place: the {c.spec.label} is not standing inside the {b.label} (at {np.round(c.position, 3)})"
    return None


def held_cup(sim: TableTop) -> int | None:
    """The cup that passes the pick check (lifted, between both pads), if any."""
    return next((cup for cup in sim.scene.graspables if pick_failure(sim, cup) is None), None)


def released(sim: TableTop, cup: int, opening: float, released_opening: float) -> bool:
    """The gripper has let go of ``cup``: open wider than a held cup, pads off it."""
    return opening >= released_opening and not sim.cup_touches_pads(cup)


def release_offset(sim: TableTop, bins: list[int], cup: int | None) -> float | None:
    """Millimetres, seen from above, from the tool centre to the nearest free slot of
    ``bins`` (the slot the expert would put ``cup`` in); None without a free slot."""
    x, y, _ = sim.tcp_position()
    offsets = []
    for b in bins:
        slot = sim.free_slot(b, ignore=cup)
        if slot is not None:
            sx, sy = sim.scene.objects[b].bin_slot_xy(slot)
            offsets.append(1000.0 * math.hypot(x - sx, y - sy))
    return min(offsets) if offsets else None


def over_any_bin(sim: TableTop, bins: list[int]) -> bool:
    """The thesis's place (4.1.3): the tool centre is above one of ``bins``' footprints."""
    x, y, _ = sim.tcp_position()
    return any(point_to_bin_distance(x, y, sim.scene.objects[b]) == 0.0 for b in bins)


def put_down_outside(sim: TableTop, cup: int, bin_index: int) -> bool:
    """The cup was let go and set down somewhere other than inside the bin: a place
    that cannot succeed any more."""
    c = sim.object_state(cup)
    return (
        not cup_within_bin(sim, cup, bin_index)
        and not sim.cup_touches_pads(cup)
        and c.position[2] < PUT_DOWN_HEIGHT
    )


def fitting_objects(sim: TableTop, obj_type: str, color: str | None, size: str | None = None) -> list[int]:
    """Free scene objects that words naming ``obj_type`` / ``color`` (/ ``size``) fit.

    Graspables come nearest the gripper's home first: the target the recorded
    demonstrations chose (:func:`lcil.scene.commands.expand`), so the oracle and
    the scorer agree with the data on which cup "the red cup" means.
    """
    free = {i for i, _ in sim.free_objects()}
    fits = [
        i
        for i, o in enumerate(sim.scene.objects)
        if i in free and o.type == obj_type and (color is None or o.color == color) and (size is None or o.size == size)
    ]
    if obj_type in GRASPABLE_TYPES:
        objects = sim.scene.objects
        fits.sort(key=lambda i: math.hypot(objects[i].x - HOME_XY[0], objects[i].y - HOME_XY[1]))
    return fits
