"""The object table F (thesis 3.2.1): C zero-padded slots of [class, x1, y1, x2, y2, px, py].

Boxes and points are normalised to [0, 1] image coordinates (x to the right, y
down) of the top camera at its nominal pose: where a world moves the camera, what it
saw is taken there (:mod:`lcil.scene.table_frame`), so a table means the same place on
the table in every world. The thesis's slot is class + box; lcil adds the object's *action point*
(px, py): where the gripper acts on it. For a cup that is its centre; for a bin it
is the free slot the next cup goes into. The thesis judged a place by the gripper
being over the bin; lcil judges that the cup stands in the bin, and which of a
bin's four slots is free is something only the image shows, so the table carries it.

The same layout comes from simulator ground truth (recording) and from the
detector (evaluation), with slots ordered by the same rule, so a policy trained
on one sees the other unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

SLOTS = 6  # C: the most objects a scene holds
FIELDS = ("class", "x1", "y1", "x2", "y2", "px", "py")
SLOT_FEATURES = len(FIELDS)
FEATURE_NAMES = tuple(f"slot{s}.{f}" for s in range(SLOTS) for f in FIELDS)


def slot_order(class_ids: Sequence[int], bboxes: Sequence[Sequence[float]]) -> list[int]:
    """Object indices in slot order: by class id, then top-left corner (row, column)."""
    return sorted(range(len(class_ids)), key=lambda i: (int(class_ids[i]), round(bboxes[i][1], 4), round(bboxes[i][0], 4)))


def box_centre(bbox: Sequence[float]) -> tuple[float, float]:
    return (bbox[0] + bbox[2]) / 2, (bbox[1] + bbox[3]) / 2


def build_table(
    class_ids: Sequence[int],
    bboxes: Sequence[Sequence[float]],
    points: Sequence[Sequence[float]] | None = None,
) -> tuple[np.ndarray, list[int]]:
    """Return (table (SLOTS, SLOT_FEATURES) float32, object index of each filled slot).

    ``points`` are the action points; missing, each box's centre.
    """
    if len(class_ids) != len(bboxes) or (points is not None and len(points) != len(bboxes)):
        raise ValueError(f"{len(class_ids)} class ids, {len(bboxes)} boxes and {len(points or bboxes)} points")
    if len(class_ids) > SLOTS:
        raise ValueError(f"{len(class_ids)} objects do not fit the table's {SLOTS} slots")
    points = points if points is not None else [box_centre(b) for b in bboxes]
    order = slot_order(class_ids, bboxes)
    table = np.zeros((SLOTS, SLOT_FEATURES), dtype=np.float32)
    for slot, i in enumerate(order):
        table[slot, 0] = class_ids[i]
        table[slot, 1:5] = bboxes[i]
        table[slot, 5:7] = points[i]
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
