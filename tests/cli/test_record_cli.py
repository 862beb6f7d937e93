"""``lcil record``'s scene options: empty bins by default, prefilled on request, bad values refused before any work."""

from lcil.cli import build_parser, main
from lcil.cli.common import demo_settings
from lcil.scene.sampler import RECORD_PREFILL


def test_recordings_start_with_empty_bins_unless_told_otherwise():
    parser = build_parser()
    assert demo_settings(parser.parse_args(["record"])).scene.prefill == RECORD_PREFILL == 0.0
    assert demo_settings(parser.parse_args(["record", "--prefill", "0.5"])).scene.prefill == 0.5


def test_a_prefill_outside_zero_to_one_is_a_one_line_error_before_recording(tmp_path, capsys):
    out = tmp_path / "data"
    assert main(["record", "--prefill", "1.5", "--episodes", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "prefill is a probability in [0, 1]; got 1.5" in err and "Traceback" not in err
    assert not out.exists()
