"""The dataset card's Scenes section says what the recording runs' settings drew."""

from recorders.card import _scenes_section


def test_the_scenes_section_reads_the_runs_settings():
    scene = {"min_cups": 2, "max_cups": 4, "min_bins": 1, "max_bins": 2, "max_objects": 6, "prefill": 0.5}
    text = "\n".join(_scenes_section({"runs": [{"settings": {"scene": scene}}, {"settings": {"scene": {**scene, "prefill": 0.0}}}]}))
    assert "- 2-4 loose cups and 1-2 bins of distinct colours (at most 6 objects" in text
    assert "with probability 0, 0.5 (`lcil record --prefill`)" in text  # two runs, two settings
    empty = "\n".join(_scenes_section({}))  # no run history: the defaults
    assert "- 1-4 loose cups and 1-3 bins" in empty and "with probability 0 (" in empty
