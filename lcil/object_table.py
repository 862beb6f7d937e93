"""The object table F (thesis 3.2.1): C zero-padded slots of [class, x1, y1, x2, y2].

Bounding boxes are normalised to [0, 1] image coordinates (x to the right, y down).
The same layout comes from simulator ground truth (recording) and from the
detector (evaluation), and slots are ordered by the same rule in both, so a policy
trained on one sees the other unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

SLOTS = 6  # C: the most objects a scene holds
SLOT_FEATURES = 5  # class id + bounding box
FEATURE_NAMES = tuple(f"slot{s}.{f}" for s in range(SLOTS) for f in ("class", "x1", "y1", "x2", "y2"))


def slot_order(class_ids: Sequence[int], bboxes: Sequence[Sequence[float]]) -> list[int]:
    """Object indices in slot order: by class id, then top-left corner (row, column)."""
    return sorted(range(len(class_ids)), key=lambda i: (int(class_ids[i]), round(bboxes[i][1], 4), round(bboxes[i][0], 4)))


def build_table(class_ids: Sequence[int], bboxes: Sequence[Sequence[float]]) -> tuple[np.ndarray, list[int]]:
    """Return (table (SLOTS, SLOT_FEATURES) float32, object index of each filled slot)."""
    if len(class_ids) != len(bboxes):
        raise ValueError(f"{len(class_ids)} class ids but {len(bboxes)} boxes")
    if len(class_ids) > SLOTS:
        raise ValueError(f"{len(class_ids)} objects do not fit the table's {SLOTS} slots")
    order = slot_order(class_ids, bboxes)
    table = np.zeros((SLOTS, SLOT_FEATURES), dtype=np.float32)
    for slot, i in enumerate(order):
        table[slot, 0] = class_ids[i]
        table[slot, 1:] = bboxes[i]
    return table, order


def slots_of(order: list[int], objects: Sequence[int]) -> list[int]:
    """Slots holding the given object indices."""
    return [order.index(i) for i in objects]
