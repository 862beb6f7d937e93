"""The object table's layout: 10 slots of class, box, action point, size and grasp turn."""

import math

import numpy as np
import pytest

from lcil.scene.object_table import (
    FIELDS,
    SLOT_FEATURES,
    SLOTS,
    build_table,
    table_turn,
    turn_columns,
)
from lcil.scene.robot import block_grasp_yaw, grasp_turn, natural_yaw


def test_the_layout_extends_the_thesis_one():
    assert (SLOTS, SLOT_FEATURES) == (10, 10)
    assert FIELDS[:7] == ("class", "x1", "y1", "x2", "y2", "px", "py")  # the 6-slot layout's fields, first


@pytest.mark.parametrize("turn", np.linspace(-math.pi / 2, math.pi / 2, 13))
def test_a_grasp_turn_reads_back_and_spans_the_column(turn):
    flag, value = turn_columns(float(turn))
    assert flag == 1.0 and 0.0 <= value <= 1.0
    assert abs(table_turn([0, 0, 0, 0, 0, 0, 0, 1, flag, value]) - turn) < 1e-12
    assert turn_columns(-math.pi / 2)[1] == 0.0 and turn_columns(math.pi / 2)[1] == 1.0  # the same grasp, both ends


def test_no_turn_reads_as_none_and_a_turn_out_of_range_is_an_error():
    assert turn_columns(None) == (0.0, 0.0) and table_turn([7, 0, 0, 0, 0, 0, 0, 0, 0, 0]) is None
    with pytest.raises(ValueError, match="grasp turn"):
        turn_columns(2.0)


def test_the_turn_is_what_the_expert_turns_the_wrist_by():
    for x, y in ((0.4, -0.2), (0.55, 0.3)):
        for block_yaw in np.linspace(-math.pi, math.pi, 25):
            turn = grasp_turn(x, y, float(block_yaw))
            assert -math.pi / 2 - 1e-9 <= turn <= math.pi / 2 + 1e-9
            assert abs(math.remainder(natural_yaw(x, y) + turn - block_grasp_yaw(x, y, float(block_yaw)), 2 * math.pi)) < 1e-9


def test_build_table_fills_size_and_turn_in_slot_order():
    boxes = [(0.5, 0.5, 0.6, 0.6), (0.1, 0.1, 0.2, 0.2), (0.3, 0.2, 0.4, 0.3)]
    table, order = build_table([14, 1, 7], boxes, sizes=["small", "large", "small"], turns=[0.4, None, None])
    assert table.shape == (SLOTS, SLOT_FEATURES) and order == [1, 2, 0]  # by class id
    assert table[:3, 7].tolist() == [1.0, 0.0, 0.0]
    assert abs(table_turn(table[2]) - 0.4) < 1e-6 and table_turn(table[0]) is None
    assert not table[3:].any()  # padding
    with pytest.raises(ValueError, match="2 sizes"):
        build_table([1, 7, 8], boxes, sizes=["small", "large"])
    with pytest.raises(ValueError, match="do not fit"):
        build_table([1] * (SLOTS + 1), [(0.1, 0.1, 0.2, 0.2)] * (SLOTS + 1))
