import math

import pytest

from lcil.scene.objects import COLOR_NAMES, OBJECT_TYPES, ObjectSpec, SceneError, SceneSpec, class_id, decode_class


def test_class_ids_round_trip_and_are_unique():
    ids = {class_id(t, c): (t, c) for t in OBJECT_TYPES for c in COLOR_NAMES}
    assert len(ids) == len(OBJECT_TYPES) * len(COLOR_NAMES)
    assert 0 not in ids  # 0 marks an empty slot
    for cid, pair in ids.items():
        assert decode_class(cid) == pair
    assert decode_class(0) is None
    assert class_id("cup", "red") == 1 and class_id("bin", "red") == 1 + len(COLOR_NAMES)


def test_unknown_colour_and_type_name_the_problem():
    with pytest.raises(SceneError, match="unknown colour 'magenta'"):
        ObjectSpec("cup", "magenta", 0.5, 0.0)
    with pytest.raises(SceneError, match="unknown object type 'plate'"):
        class_id("plate", "red")
    with pytest.raises(SceneError, match="out of range"):
        decode_class(99)


def test_scene_json_round_trip():
    scene = SceneSpec(
        objects=(ObjectSpec("cup", "red", 0.4, 0.1, 0.3), ObjectSpec("bin", "blue", 0.6, -0.2, 1.0)), seed=7
    )
    back = SceneSpec.from_dict(scene.to_dict())
    assert back == scene
    assert back.graspables == [0] and back.bins == [1]


def test_malformed_scene_description_is_a_scene_error():
    with pytest.raises(SceneError, match="malformed"):
        SceneSpec.from_dict({"objects": [{"type": "cup"}]})


def test_bin_slots_form_a_rotated_grid():
    b = ObjectSpec("bin", "green", 0.5, 0.0, math.pi / 4)
    slots = [b.bin_slot_xy(s) for s in range(4)]
    # Four distinct slots, all at the same distance from the bin centre.
    assert len({(round(x, 6), round(y, 6)) for x, y in slots}) == 4
    radii = {round(math.hypot(x - b.x, y - b.y), 6) for x, y in slots}
    assert len(radii) == 1
    with pytest.raises(SceneError):
        ObjectSpec("cup", "red", 0, 0).bin_slot_xy(0)
