"""``lcil bench precision``: where the policy's primitive puts the hand at a grasp or a
release, teacher-forced on recorded sub-task episodes.

Closed loop, a place's error is the policy's plan plus its drift; this bench takes the
drift away. From a recorded frame (state, object table, words, start state and time as
recorded) the policy plans its primitive; evaluated at the phase of the episode's key
action (a pick's first closing command, a place's first opening one), forward
kinematics gives the tool centre it aims at, compared with where the demonstration's
key action puts it (seen from above, mm). Frames are taken at fractions of the way to
the key action, so the table shows whether the plan sharpens as the hand gets there.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lcil.scene.robot import MAX_OPENING
from lcil.training.recipe import key_index

DEFAULT_FRACTIONS = (0.0, 0.5, 0.9)
COLUMNS = (
    "observation.state", "observation.environment_state", "action", "lcil.target_slot", "lcil.target_mask",
    "lcil.start_state", "lcil.phase", "lcil.phase_step", "timestamp", "episode_index", "task_index",
)


class PrecisionBenchError(ValueError):
    """The dataset or the request cannot be benched; the message says why."""


@dataclass(frozen=True)
class PrecisionRow:
    kind: str  # "pick" (the grasp) or "place" (the release)
    fraction: float  # of the way from the episode's start to its key action
    n: int
    mean_mm: float
    median_mm: float
    p90_mm: float
    max_mm: float


def key_action(gripper: np.ndarray) -> tuple[str, int] | None:
    """(kind, index) of an episode's key action from its gripper commands (m): a pick
    starts open and closes, a place starts closed and opens; None when neither happens."""
    k = key_index(gripper)
    return None if k is None else ("pick" if gripper[0] > MAX_OPENING / 2 else "place", k)


def _read(dataset: Path, first_episode: int, episodes: int) -> tuple[dict[str, np.ndarray], dict[int, str]]:
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    info_file = dataset / "meta" / "info.json"
    if not info_file.is_file():
        raise PrecisionBenchError(f"{dataset} is not a LeRobot dataset (no meta/info.json)")
    features = json.loads(info_file.read_text())["features"]
    missing = [c for c in COLUMNS if c not in features]
    if missing:
        raise PrecisionBenchError(f"{dataset} lacks the columns {missing}; was it recorded by lcil record?")
    if "lcil.subtask" in features:
        raise PrecisionBenchError(f"{dataset} holds command episodes; the bench reads sub-task episodes (lcil record's default)")
    last = first_episode + episodes
    tables = []
    for f in sorted((dataset / "data").glob("*/*.parquet")):
        t = pq.read_table(f, columns=list(COLUMNS))
        ep = t.column("episode_index")
        tables.append(t.filter(pc.and_(pc.greater_equal(ep, first_episode), pc.less(ep, last))))
    table = pa.concat_tables(tables)
    if table.num_rows == 0:
        raise PrecisionBenchError(f"{dataset} has no episodes in [{first_episode}, {last})")
    cols = {}
    for name in COLUMNS:
        values = table.column(name).to_numpy(zero_copy_only=False)
        cols[name] = np.stack(values).astype(np.float32) if values.dtype == object else values
    tasks = pq.read_table(dataset / "meta" / "tasks.parquet").to_pandas()
    if "task" not in tasks.columns:
        tasks = tasks.reset_index()
    return cols, dict(zip(tasks["task_index"].astype(int), tasks["task"]))


def bench_precision(
    checkpoint: str | Path,
    dataset: str | Path,
    first_episode: int = 0,
    episodes: int = 200,
    fractions: tuple[float, ...] = DEFAULT_FRACTIONS,
) -> list[PrecisionRow]:
    """Teacher-forced grasp and release errors of ``checkpoint`` on ``episodes`` recorded
    episodes from ``first_episode`` on, one row per kind and fraction."""
    import torch

    from lcil.control.controllers import load_policy
    from lcil.evaluation.scenes import command_for
    from lcil.sim.table_top import TableTop

    if episodes < 1 or first_episode < 0:
        raise PrecisionBenchError(f"--episodes must be positive and --first-episode not negative; got {episodes}, {first_episode}")
    if not fractions or any(not 0.0 <= f <= 1.0 for f in fractions):
        raise PrecisionBenchError(f"fractions must lie in [0, 1]; got {fractions}")
    cols, tasks = _read(Path(dataset), first_episode, episodes)
    policy, pre, post = load_policy(checkpoint)
    arm = TableTop(command_for(0, "sorting")[0]).ik  # forward kinematics of the recording's arm

    frames, key_frames, kinds, fracs = [], [], [], []
    episode = cols["episode_index"]
    for e in np.unique(episode):
        rows = np.flatnonzero(episode == e)
        key = key_action(cols["action"][rows, 7])
        if key is None:
            continue
        kind, k = key
        for f in fractions:
            frames.append(rows[int(round(f * k))])
            key_frames.append(rows[k])
            kinds.append(kind)
            fracs.append(f)
    if not frames:
        raise PrecisionBenchError("no episode in the range closes or opens the gripper")
    idx, key_idx = np.array(frames), np.array(key_frames)
    batch = {name: torch.as_tensor(cols[name][idx]) for name in COLUMNS if name not in ("task_index", "action")}
    batch["task"] = [tasks[int(t)] for t in cols["task_index"][idx]]
    # Action k is the target of frame k + 1: it sits at phase phi*_k + dphi*.
    key_phase = torch.as_tensor(cols["lcil.phase"][key_idx] + cols["lcil.phase_step"][key_idx]).view(-1, 1)
    with torch.no_grad():
        planned = post(policy.planned_actions(pre(batch), key_phase)[:, 0]).cpu().numpy()
    errors = np.array([
        1000.0 * np.linalg.norm((arm.forward(p[:7].astype(float))[0] - arm.forward(cols["action"][k][:7].astype(float))[0])[:2])
        for p, k in zip(planned, key_idx)
    ])
    out = []
    for kind in ("pick", "place"):
        for f in fractions:
            sel = np.array([(kk == kind and ff == f) for kk, ff in zip(kinds, fracs)])
            if sel.any():
                v = errors[sel]
                out.append(PrecisionRow(kind, f, int(sel.sum()), float(v.mean()), float(np.median(v)),
                                        float(np.percentile(v, 90)), float(v.max())))
    return out


def markdown(rows: list[PrecisionRow]) -> str:
    lines = [
        "| sub-task | planned from (fraction of the way to the key action) | episodes | mean mm | median mm | p90 mm | max mm |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r.kind} ({'grasp' if r.kind == 'pick' else 'release'}) | {r.fraction:.2f} | {r.n} | {r.mean_mm:.2f} | "
        f"{r.median_mm:.2f} | {r.p90_mm:.2f} | {r.max_mm:.2f} |"
        for r in rows
    ]
    return "\n".join(lines)


def as_dict(rows: list[PrecisionRow]) -> list[dict]:
    return [asdict(r) for r in rows]
