"""``lcil train`` (the ``make train`` recipe) and ``lcil bench policy``."""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from lcil.cli.common import UsageError, require_checkpoint
from lcil.evaluation.precision_bench import DEFAULT_FRACTIONS
from lcil.training.recipe import DATASET, OUTPUT, Recipe


def cmd_train(args) -> int:
    from lcil.training.recipe import check_output, episodes_in, train

    recipe = Recipe(
        episodes=args.episodes, steps=args.steps, batch_size=args.batch_size, lr=args.lr,
        num_workers=args.num_workers, seed=args.seed, key_weight=args.key_weight,
        key_window_weight=args.key_window_weight,
        state_noise=args.state_noise,
    )
    dataset, output = Path(args.dataset), Path(args.output)
    check_output(output)  # before recording or copying anything
    have = episodes_in(dataset)
    if have < recipe.episodes:
        _check_top_up(dataset, have, recipe.episodes)
        from lcil.demos.rollout import DemoSettings
        from lcil.scene.sampler import RECORD_PREFILL, SceneConfig
        from recorders.record import RecordRequest, record

        print(f"lcil train: {dataset} has {have} episodes; recording {recipe.episodes - have} more", file=sys.stderr)
        settings = DemoSettings(scene=SceneConfig(prefill=RECORD_PREFILL))  # lcil record's defaults
        # An interrupted top-up's logs are recovered first and count toward what is missing.
        record(RecordRequest(out=dataset, episodes=recipe.episodes - have, workers=os.cpu_count() or 1,
                             argv="lcil train (top-up)", settings=settings, count_recovered=True))
    checkpoint = train(recipe, dataset, output, device=args.device)
    print(f"trained checkpoint: {checkpoint}")
    return 0


def _check_top_up(dataset: Path, have: int, want: int) -> None:
    """The top-up records with ``lcil record``'s defaults (the thesis world): refused for
    a dataset with episodes of another world, which it would silently mix in."""
    if have == 0:
        return
    from recorders.world_meta import episode_worlds

    worlds = {"+".join(w.get("axes", ())) or "varied" for w in episode_worlds(dataset, have) if w is not None}
    if worlds:
        raise UsageError(
            f"{dataset} holds {have} episodes, some of the varied world ({', '.join(sorted(worlds))}), and lcil train's "
            f"top-up would add {want - have} of the thesis world: record them yourself (lcil record --out {dataset} "
            f"--world varied [--axis ...] --episodes {want - have}) or train on what is there (--episodes {have})")


def cmd_bench_policy(args) -> int:
    from lcil.evaluation.metrics import strict_json
    from lcil.evaluation.subtask_bench import bench_subtasks, select_action_latency

    require_checkpoint(args.checkpoint, "--checkpoint")
    results = {}
    for task in args.tasks.split(","):
        score = bench_subtasks(args.checkpoint, task, args.episodes, args.seed, args.batch, args.device, args.object_table)
        results[task] = score.as_dict()
        print(score.summary())
    results["select_action"] = select_action_latency(args.checkpoint)
    print(f"select_action: {results['select_action']['mean_ms']:.3f} ms mean on one core")
    if args.json:
        Path(args.json).write_text(strict_json(results, indent=2))
    return 0


def cmd_bench_loader(args) -> int:
    from lcil.evaluation.metrics import strict_json
    from lcil.training.loader_bench import as_dict, bench_readers, bench_steps, markdown, video_free_copy
    from lcil.training.recipe import TrainError, episodes_in

    dataset = Path(args.dataset)
    if episodes_in(dataset) == 0:
        raise TrainError(f"{dataset} holds no recorded episodes; run lcil record first")
    if args.samples < 1 or args.steps < 0:
        raise TrainError(f"--samples must be positive and --steps not negative; got {args.samples}, {args.steps}")
    with tempfile.TemporaryDirectory(prefix="lcil-bench-loader-") as tmp:
        plain = video_free_copy(dataset, Path(tmp) / "novideo")
        readers = bench_readers(dataset, plain, Recipe.horizon, args.samples)
        steps = bench_steps(dataset, plain, args.steps) if args.steps else []
    print(markdown(readers, steps))
    if args.json:
        Path(args.json).write_text(strict_json(as_dict(readers, steps), indent=2))
    return 0


def cmd_bench_curve(args) -> int:
    from lcil.evaluation import curve
    from lcil.evaluation.metrics import strict_json
    from lcil.training.recipe import TrainError

    try:
        sizes = [int(v) for v in args.episodes.split(",")]
    except ValueError as exc:
        raise TrainError(f"--episodes must be sizes separated by commas, e.g. 250,500,1000; got {args.episodes!r}") from exc
    out = Path(args.out)
    points = curve.learning_curve(
        Path(args.dataset), out, sizes, seed=args.seed, scenes=args.scenes, workers=args.workers, steps=args.steps
    )
    print(curve.markdown(points))
    print(f"plot: {curve.plot(points, out / 'learning_curve.png')}")
    (out / "learning_curve.json").write_text(strict_json(curve.as_dict(points), indent=2))
    return 0


def cmd_bench_precision(args) -> int:
    from lcil.evaluation.metrics import strict_json
    from lcil.evaluation.precision_bench import PrecisionBenchError, as_dict, bench_precision, markdown

    require_checkpoint(args.checkpoint, "--checkpoint")
    try:
        fractions = tuple(float(f) for f in args.fractions.split(","))
    except ValueError as exc:
        raise PrecisionBenchError(f"--fractions must be numbers separated by commas, e.g. 0,0.5,0.9; got {args.fractions!r}") from exc
    rows = bench_precision(args.checkpoint, args.dataset, args.first_episode, args.episodes, fractions)
    print(markdown(rows))
    if args.json:
        Path(args.json).write_text(strict_json(as_dict(rows), indent=2))
    return 0


def register(sub) -> None:
    tr = sub.add_parser("train", help="train the lcil policy with stock lerobot-train (the make train recipe)")
    tr.add_argument("--dataset", default=str(DATASET))
    tr.add_argument("--output", default=str(OUTPUT))
    tr.add_argument(
        "--episodes", type=int, default=Recipe.episodes,
        help="train on the dataset's first N episodes, recording up to N where it holds fewer",
    )
    tr.add_argument("--steps", type=int, default=Recipe.steps)
    tr.add_argument("--batch-size", type=int, default=Recipe.batch_size)
    tr.add_argument("--lr", type=float, default=Recipe.lr)
    tr.add_argument("--num-workers", type=int, default=Recipe.num_workers)
    tr.add_argument("--seed", type=int, default=Recipe.seed, help="lerobot-train's seed (initial weights, batch order)")
    tr.add_argument("--key-weight", type=float, default=Recipe.key_weight,
                    help="weight of the policy's loss on each sub-task's key action (grasp, release)")
    tr.add_argument("--key-window-weight", type=float, default=Recipe.key_window_weight,
                    help="extra trajectory-loss weight on the demonstrated actions near each key action")
    tr.add_argument("--state-noise", type=float, default=None,
                    help="std of the noise added to the normalised robot state in training (default: the policy's own)")
    tr.add_argument("--device", default="cpu")
    tr.set_defaults(func=cmd_train)


def register_bench(bench_sub) -> None:
    bc = bench_sub.add_parser("curve", help="learning curve: the make train recipe on the first N episodes, then lcil eval")
    bc.add_argument("--dataset", default=str(DATASET))
    bc.add_argument("--out", default="outputs/curve", help="one folder per size (episodes-N/train, episodes-N/eval)")
    bc.add_argument("--episodes", default="250,500,1000,2000", help="training set sizes, comma-separated")
    bc.add_argument("--seed", type=int, default=Recipe.seed)
    bc.add_argument("--scenes", type=int, default=600)
    bc.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    bc.add_argument("--steps", type=int, default=Recipe.steps, help="training steps per size (the recipe's)")
    bc.set_defaults(func=cmd_bench_curve)

    bl = bench_sub.add_parser("loader", help="where a training step's time goes: LeRobot's reader and lerobot-train steps")
    bl.add_argument("--dataset", default=str(DATASET))
    bl.add_argument("--samples", type=int, default=500, help="samples read per reader")
    bl.add_argument("--steps", type=int, default=500, help="lerobot-train steps per window source (0: readers only)")
    bl.add_argument("--json", default=None, help="also write the result as JSON here")
    bl.set_defaults(func=cmd_bench_loader)

    bq = bench_sub.add_parser(
        "precision", help="teacher-forced: where the policy plans the hand at a grasp or a release, against the demonstration"
    )
    bq.add_argument("--checkpoint", default=str(OUTPUT / "checkpoints" / "last" / "pretrained_model"))
    bq.add_argument("--dataset", default=str(DATASET))
    bq.add_argument("--first-episode", type=int, default=0)
    bq.add_argument("--episodes", type=int, default=200, help="recorded episodes read from --first-episode on")
    bq.add_argument("--fractions", default=",".join(map(str, DEFAULT_FRACTIONS)),
                    help="frames planned from, as fractions of the way to the key action")
    bq.add_argument("--json", default=None)
    bq.set_defaults(func=cmd_bench_precision)

    bp = bench_sub.add_parser("policy", help="an lcil checkpoint on single sub-tasks in unseen scenes")
    bp.add_argument("--checkpoint", default=str(OUTPUT / "checkpoints" / "last" / "pretrained_model"))
    bp.add_argument("--tasks", default="LcilPick-v0,LcilPlace-v0")
    bp.add_argument("--episodes", type=int, default=200)
    bp.add_argument("--seed", type=int, default=0, help="first evaluation scene seed")
    bp.add_argument("--batch", type=int, default=10)
    bp.add_argument("--device", default="cpu")
    bp.add_argument("--object-table", default="detector", choices=("detector", "ground_truth"))
    bp.add_argument("--json", default=None)
    bp.set_defaults(func=cmd_bench_policy)
