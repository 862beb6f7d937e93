"""``lcil bench precision``: teacher-forced grasp and release points of a checkpoint."""

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from lcil.cli import main
from lcil.evaluation.precision_bench import PrecisionBenchError, bench_precision, key_action


def test_the_key_action_is_where_the_gripper_command_first_moves():
    closing = np.r_[np.full(5, 0.08), [0.075, 0.05, 0.025], np.zeros(3)]
    assert key_action(closing) == ("pick", 6)  # 5 mm closed is not yet a grasp
    opening = np.r_[np.zeros(7), [0.005, 0.02, 0.06], np.full(4, 0.065)]
    assert key_action(opening) == ("place", 8)  # 5 mm is not yet a release
    assert key_action(np.full(10, 0.08)) is None


def _episode_kinds(root):
    """Pick / place per recorded episode, read straight from the parquet files."""
    kinds = {}
    for f in sorted((root / "data").glob("*/*.parquet")):
        t = pq.read_table(f, columns=["action", "episode_index"])
        actions = np.stack(t.column("action").to_numpy(zero_copy_only=False))
        episodes = t.column("episode_index").to_numpy()
        for e in np.unique(episodes):
            kinds[int(e)] = "pick" if actions[episodes == e][0, 7] > 0.04 else "place"
    return kinds


def test_the_bench_plans_from_recorded_frames_of_each_kind(tiny_dataset, tiny_checkpoint, tmp_path, capsys):
    kinds = _episode_kinds(tiny_dataset)
    rows = bench_precision(tiny_checkpoint, tiny_dataset, first_episode=2, episodes=8, fractions=(0.0, 0.9))
    wanted = {k: sum(1 for e, v in kinds.items() if 2 <= e < 10 and v == k) for k in ("pick", "place")}
    assert {(r.kind, r.fraction) for r in rows} == {(k, f) for k in wanted if wanted[k] for f in (0.0, 0.9)}
    for r in rows:
        assert r.n == wanted[r.kind]
        assert np.isfinite(r.mean_mm) and 0.0 <= r.median_mm <= r.p90_mm <= r.max_mm
        assert r.mean_mm > 0.0  # a 20-step checkpoint is nowhere near the demonstration
    out = tmp_path / "precision.json"
    assert main(["bench", "precision", "--checkpoint", str(tiny_checkpoint), "--dataset", str(tiny_dataset),
                 "--episodes", "4", "--fractions", "0.5", "--json", str(out)]) == 0
    table = capsys.readouterr().out
    assert "| place (release) | 0.50 |" in table or "| pick (grasp) | 0.50 |" in table
    assert {r["fraction"] for r in json.loads(out.read_text())} == {0.5}


def test_bad_requests_are_clear_errors(tiny_dataset, tiny_checkpoint, tmp_path, capsys):
    with pytest.raises(PrecisionBenchError, match=r"no episodes in \[50, 52\)"):
        bench_precision(tiny_checkpoint, tiny_dataset, first_episode=50, episodes=2)
    with pytest.raises(PrecisionBenchError, match="fractions must lie in"):
        bench_precision(tiny_checkpoint, tiny_dataset, fractions=(1.5,))
    with pytest.raises(PrecisionBenchError, match="not a LeRobot dataset"):
        bench_precision(tiny_checkpoint, tmp_path)
    assert main(["bench", "precision", "--checkpoint", str(tiny_checkpoint), "--dataset", str(tiny_dataset),
                 "--fractions", "half"]) == 2
    assert "--fractions must be numbers" in capsys.readouterr().err
