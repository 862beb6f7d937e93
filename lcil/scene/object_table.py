"""The object table F (thesis 3.2.1): C = 10 zero-padded slots of
[class, x1, y1, x2, y2, px, py, size, turns, turn].

Boxes and points are normalised to [0, 1] image coordinates (x to the right, y
down) of the top camera at its nominal pose: where a world moves the camera, what it
saw is taken there (:mod:`lcil.scene.table_frame`), so a table means the same place on
the table in every world. The thesis's slot is class + box; lcil adds the object's *action point*
(px, py): where the gripper acts on it. For a cup that is its centre; for a bin it
is the free slot the next cup goes into. The thesis judged a place by the gripper
being over the bin; lcil judges that the cup stands in the bin, and which of a
bin's four slots is free is something only the image shows, so the table carries it.

The shapes axis adds two more things the hand needs: the object's size class (0 small,
1 large: a small cup takes a narrower opening, and commands name sizes) and, for an
object whose grasp turns with it (a block: ``turns`` 1), how far the wrist turns from
its natural yaw to close across it (:func:`lcil.scene.robot.grasp_turn`), as
``turn`` = turn / pi + 1/2 in [0, 1]. That is the one number the demonstration's
wrist follows, and linearly: the expert takes the half turn of the grasp nearer the
natural yaw, so its wrist jumps by a half turn where a block's turn crosses +-90
degrees, and this column jumps with it (0 and 1 are the same grasp). The block's own
yaw (a doubled angle, say) would leave the policy to learn that jump, whose place
depends on where the block stands. Objects without one (round cups and cylinders;
bins, whose action point names the slot) get (0, 0). Every world has the same 10
slots (the crowd axis's most objects; other scenes pad), so datasets of all worlds
merge.

The same layout comes from simulator ground truth (recording) and from the
detector (evaluation), with slots ordered by the same rule, so a policy trained
on one sees the other unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from lcil.scene.objects import SIZES

SLOTS = 10  # C: the most objects a scene holds
FIELDS = ("class", "x1", "y1", "x2", "y2", "px", "py", "size", "turns", "turn")
SLOT_FEATURES = len(FIELDS)
FEATURE_NAMES = tuple(f"slot{s}.{f}" for s in range(SLOTS) for f in FIELDS)
# The layout before the shapes axis was 6 slots of the first 7 fields; a policy trained
# on it reads this table cut to its first slots and fields (the plug-in's
# ``LcilPolicy._object_table``), while the scene fits them.
SIZE_FIELD, TURN_FIELDS = FIELDS.index("size"), slice(FIELDS.index("turns"), FIELDS.index("turn") + 1)


def slot_order(class_ids: Sequence[int], bboxes: Sequence[Sequence[float]]) -> list[int]:
    """Object indices in slot order: by class id, then top-left corner (row, column)."""
    return sorted(range(len(class_ids)), key=lambda i: (int(class_ids[i]), round(bboxes[i][1], 4), round(bboxes[i][0], 4)))


def box_centre(bbox: Sequence[float]) -> tuple[float, float]:
    return (bbox[0] + bbox[2]) / 2, (bbox[1] + bbox[3]) / 2


def turn_columns(turn: float | None) -> tuple[float, float]:
    """(turns, turn) of an object whose grasp turns the wrist ``turn`` radians from its
    natural yaw (in [-pi/2, pi/2]; None: a grasp that does not turn with the object)."""
    if turn is None:
        return 0.0, 0.0
    if not -math.pi / 2 - 1e-9 <= turn <= math.pi / 2 + 1e-9:
        raise ValueError(f"a grasp turn lies in [-pi/2, pi/2]; got {turn}")
    return 1.0, min(max(turn / math.pi + 0.5, 0.0), 1.0)


def table_turn(row: Sequence[float]) -> float | None:
    """The grasp turn a table row carries, radians (None: none)."""
    if float(row[TURN_FIELDS.start]) == 0.0:
        return None
    return (float(row[TURN_FIELDS.start + 1]) - 0.5) * math.pi


def build_table(
    class_ids: Sequence[int],
    bboxes: Sequence[Sequence[float]],
    points: Sequence[Sequence[float]] | None = None,
    sizes: Sequence[str] | None = None,
    turns: Sequence[float | None] | None = None,
) -> tuple[np.ndarray, list[int]]:
    """Return (table (SLOTS, SLOT_FEATURES) float32, object index of each filled slot).

    ``points`` are the action points (missing: each box's centre); ``sizes`` the size
    classes (missing: all small, 0); ``turns`` the grasp turns (:func:`turn_columns`;
    missing: none).
    """
    n = len(class_ids)
    for name, values in (("boxes", bboxes), ("points", points), ("sizes", sizes), ("turns", turns)):
        if values is not None and len(values) != n:
            raise ValueError(f"{n} class ids but {len(values)} {name}")
    if n > SLOTS:
        raise ValueError(f"{n} objects do not fit the table's {SLOTS} slots")
    points = points if points is not None else [box_centre(b) for b in bboxes]
    order = slot_order(class_ids, bboxes)
    table = np.zeros((SLOTS, SLOT_FEATURES), dtype=np.float32)
    for slot, i in enumerate(order):
        table[slot, 0] = class_ids[i]
        table[slot, 1:5] = bboxes[i]
        table[slot, 5:7] = points[i]
        table[slot, SIZE_FIELD] = SIZES.index(sizes[i]) if sizes is not None else 0
        table[slot, TURN_FIELDS] = turn_columns(turns[i] if turns is not None else None)
    return table, order


def slot_mask(slot_objects: Sequence[int | None], objects: Sequence[int]) -> np.ndarray:
    """(SLOTS,) bool: the filled slots that show one of ``objects`` (scene indices).

    ``slot_objects`` names the scene object in each filled slot (None for a detection
    that matches none); padding slots are never marked.
    """
    wanted = set(objects)
    mask = np.zeros(SLOTS, dtype=bool)
    for slot, obj in enumerate(slot_objects):
        mask[slot] = obj is not None and obj in wanted
    return mask
