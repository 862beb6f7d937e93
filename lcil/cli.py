"""The ``lcil`` command line: ``lcil record``, ``lcil convert``, ``lcil bench record``.

Heavy modules (MuJoCo, LeRobot, torch) are imported inside the sub-commands, so
``lcil --help`` and input errors answer at once.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # never reach for the Hub

DEFAULT_OUT = Path("datasets/lcil/pick_place")
DEFAULT_EPISODES = 200


class UsageError(ValueError):
    """Bad command-line input."""


def _range(text: str, what: str) -> tuple[int, int]:
    try:
        parts = [int(p) for p in text.split("-")]
    except ValueError:
        raise UsageError(f"--{what} takes a number or a range such as 1-4; got {text!r}") from None
    if len(parts) == 1:
        return parts[0], parts[0]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise UsageError(f"--{what} takes a number or a range such as 1-4; got {text!r}")


def _colors(text: str) -> tuple[str, ...]:
    return tuple(c.strip().lower() for c in text.split(",") if c.strip())


def _image_size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--image-size takes HEIGHTxWIDTH such as 240x320; got {text!r}") from None
    return h, w


def _add_scene_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("scene")
    g.add_argument("--cups", default="1-4", help="cups per scene, a number or MIN-MAX (default 1-4)")
    g.add_argument("--bins", default="1-3", help="bins per scene, a number or MIN-MAX (default 1-3)")
    g.add_argument("--max-objects", type=int, default=6, help="most objects in one scene (default 6)")
    g.add_argument("--cup-colors", default="red,green,blue,yellow", help="comma-separated cup colours")
    g.add_argument("--bin-colors", default="red,green,blue,yellow", help="comma-separated bin colours")
    g.add_argument("--image-size", default="240x320", help="top camera HEIGHTxWIDTH (up to 320x569, the thesis's)")
    g.add_argument("--fps", type=int, default=10, help="control and frame rate (default 10)")
    g.add_argument(
        "--labels",
        default="varied",
        choices=("varied", "canonical"),
        help="sub-task instructions: varied wordings (default) or only the canonical one",
    )


def _settings(args):
    from lcil.sampler import SceneConfig
    from lcil.sim.scene import CameraConfig
    from recorders.rollout import RecordSettings

    min_cups, max_cups = _range(args.cups, "cups")
    min_bins, max_bins = _range(args.bins, "bins")
    scene = SceneConfig(
        min_cups=min_cups,
        max_cups=max_cups,
        min_bins=min_bins,
        max_bins=max_bins,
        max_objects=args.max_objects,
        cup_colors=_colors(args.cup_colors),
        bin_colors=_colors(args.bin_colors),
    )
    h, w = _image_size(args.image_size)
    if args.fps < 1 or 500 % args.fps:
        raise UsageError(f"--fps must divide the 500 Hz physics rate (e.g. 5, 10, 20, 25, 50); got {args.fps}")
    return RecordSettings(scene=scene, camera=CameraConfig(height=h, width=w), fps=args.fps, labels=args.labels)


def _cmd_record(args) -> int:
    from recorders.record import RecordRequest, record

    settings = _settings(args)
    request = RecordRequest(
        out=Path(args.out),
        episodes=args.episodes,
        seed=args.seed,
        workers=args.workers,
        settings=settings,
        repo_id=args.repo_id,
        vcodec=args.vcodec,
        progress=not args.quiet,
        argv="lcil " + shlex.join(sys.argv[1:]),
        backend=args.backend,
        ray_address=args.address,
    )
    summary = record(request)
    failed = summary.failed_subtasks
    attempted = summary.episodes + failed
    rate = summary.episodes / attempted if attempted else 1.0
    print(
        f"recorded {summary.episodes} episodes ({summary.frames} frames) from {len(summary.scenes)} scenes "
        f"(seeds {summary.first_seed}..{summary.last_seed}) into {request.out} in {summary.seconds:.0f} s"
    )
    print(f"expert sub-task success {rate:.4f}: {failed} failed and were not saved", end="")
    print("" if not failed else " (" + ", ".join(f"{k}: {v}" for k, v in summary.failures.items()) + ")")
    if summary.recovered:
        print(f"recovered {summary.recovered} episodes logged by an interrupted run")
    if summary.nodes:
        print("episodes per Ray node: " + ", ".join(f"{n}: {k}" for n, k in sorted(summary.nodes.items())))
    return 0


def _cmd_convert(args) -> int:
    from recorders.convert import convert

    n = convert([Path(p) for p in args.logs], Path(args.out), repo_id=args.repo_id, vcodec=args.vcodec)
    print(f"converted {n} episodes into {args.out}")
    return 0


def _cmd_bench(args) -> int:
    from recorders.bench import bench_record

    result = bench_record(
        episodes=args.episodes, workers=args.workers, settings=_settings(args), json_out=args.json
    )
    print(result.markdown())
    return 0


def _cmd_bench_expert(args) -> int:
    from recorders.bench import bench_expert

    result = bench_expert(scenes=args.scenes, workers=args.workers, first_seed=args.seed, settings=_settings(args))
    print(result.markdown())
    return 0 if result.success_rate >= 0.99 else 1


def _cmd_parse(args) -> int:
    import json

    from lcil.language.parser import ParseError, load_scene, parse

    try:
        scene = load_scene(Path(args.scene)) if args.scene else []
        subtasks = parse(args.text, scene)
    except ParseError as exc:
        print(f"lcil parse: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"subtasks": [s.to_json() for s in subtasks]}, indent=None if args.compact else 2))
    return 0


def _cmd_setup(args) -> int:
    from lcil.language.setup_data import setup

    setup(quiet=args.quiet)
    return 0


def _cmd_bench_ray(args) -> int:
    from recorders.bench import bench_ray

    rows = bench_ray(episodes=args.episodes, settings=_settings(args))
    print(f"| backend | episodes | seconds | episodes/s | episodes per node |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['backend']} | {r['episodes']} | {r['seconds']} | {r['episodes_per_s']:.2f} | {r['nodes'] or '-'} |")
    return 0


def _cmd_bench_language(args) -> int:
    from lcil.language.evaluate import parse_latency, tag_accuracy_table

    print(tag_accuracy_table(args.commands))
    lat = parse_latency(args.commands)
    print()
    print("| parse latency after load (best of 3 per command) | mean | median | p99 | max | worst single call |")
    print("|---|---|---|---|---|---|")
    print(
        f"| {args.commands} generated commands | {lat['mean_ms']:.2f} ms | {lat['p50_ms']:.2f} ms | "
        f"{lat['p99_ms']:.2f} ms | {lat['max_ms']:.2f} ms | {lat['worst_single_call_ms']:.1f} ms |"
    )
    return 0


def _cmd_detect(args) -> int:
    import json

    from PIL import Image

    from lcil.expert import ScriptedExpert
    from lcil.perception.detector import ColorDetector, draw
    from lcil.sim.scene import TableTop
    from recorders.rollout import plan_scene

    settings = _settings(args)
    settings = type(settings)(scene=settings.scene, camera=settings.camera, fps=settings.fps, split=args.split)
    scene, command, subtasks, _ = plan_scene(args.seed, settings)
    sim = TableTop(scene, settings.camera, settings.fps)
    try:
        expert = ScriptedExpert(sim)
        done = subtasks[: args.subtasks]
        for sub in done:  # run part of the command first: cups in bins, the arm back home
            plan = expert.plan_pick(sub.target) if sub.action == "pick" else expert.plan_place(sub.target)
            for action in plan.actions:
                sim.step(action)
        image = sim.render()
        table, detections = ColorDetector().object_table(image)
        truth = [(i, o) for i, o in sim.free_objects()]
    finally:
        sim.close()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"detect-{args.split}-{args.seed}" + (f"-after{len(done)}" if done else "")
    Image.fromarray(draw(image, detections)).save(out / f"{stem}.png")
    Image.fromarray(image).save(out / f"{stem}-raw.png")
    (out / f"{stem}.json").write_text(
        json.dumps(
            {
                "command": command.text,
                "subtasks_done": [s.text for s in done],
                "detections": [
                    {"slot": k, "type": d.type, "color": d.color, "bbox": d.bbox, "point": d.point}
                    for k, d in enumerate(detections)
                ],
                "ground_truth": [{"type": o.spec.type, "color": o.spec.color, "bbox": o.bbox.tolist()} for _, o in truth],
                "object_table": table.tolist(),
            },
            indent=2,
        )
    )
    print(f"{len(detections)} objects detected ({len(truth)} on the table); wrote {out / (stem + '.png')}")
    return 0


def _cmd_bench_detector(args) -> int:
    from lcil.perception.evaluate import benchmark

    r = benchmark(args.scenes, Path(args.out), first_seed=args.seed)
    f, p, t = r["first_frames"], r["pick_starts"], r["ms_per_frame"]
    print("| frames | objects | detected | accuracy | false positives | mean IoU | min IoU |")
    print("|---|---|---|---|---|---|---|")
    for name, m in ((f"first frame of {f['frames']} scenes", f), (f"{p['frames']} pick starts after the first", p)):
        print(
            f"| {name} | {m['objects']} | {m['detected']} | {m['accuracy']:.4f} | {m['false_positives']} | "
            f"{m['mean_iou']:.3f} | {m['min_iou']:.3f} |"
        )
    print("\n| action points | frames | n | median error | within 3 px | max |")
    print("|---|---|---|---|---|---|")
    for name, m in (("first frames", f), ("pick starts", p)):
        for kind, e in m["action_points"].items():
            print(f"| {kind} | {name} | {e['n']} | {e['median_px']:.2f} px | {e['within_3px']:.4f} | {e['max_px']:.1f} px |")
    print(f"\ndetector: {t['mean']:.2f} ms mean, {t['p99']:.2f} ms p99, {t['max']:.2f} ms max per 240x320 frame")
    print(f"confusion matrices and metrics.json in {args.out}")
    return 0


def _cmd_train(args) -> int:
    from lcil.train import Recipe, train

    recipe = Recipe(
        episodes=args.episodes, steps=args.steps, batch_size=args.batch_size, lr=args.lr, num_workers=args.num_workers
    )
    checkpoint = train(recipe, Path(args.dataset), Path(args.output), device=args.device)
    print(f"trained checkpoint: {checkpoint}")
    return 0


def _require_checkpoint(path: str, flag: str) -> None:
    if not (Path(path) / "config.json").is_file():
        raise UsageError(f"{flag} {path}: no checkpoint there (expected config.json); run make train first")


def _check_controller(args) -> None:
    """``--policy PATH`` or ``--expert``, exactly one, and the checkpoint must be there."""
    if args.expert == bool(args.policy):
        raise UsageError("give exactly one of --policy PATH or --expert")
    if args.policy:
        _require_checkpoint(args.policy, "--policy")


def _cmd_bench_policy(args) -> int:
    import json

    from lcil.policy_bench import evaluate, select_action_latency

    _require_checkpoint(args.checkpoint, "--checkpoint")

    results = {}
    for task in args.tasks.split(","):
        score = evaluate(args.checkpoint, task, args.episodes, args.seed, args.batch, args.device, args.object_table)
        results[task] = score.as_dict()
        r = results[task]
        print(
            f"{task}: success {r['success_rate']:.3f}, attention {r['attention_accuracy']:.3f}, "
            f"selection {r['selection_accuracy']:.3f} over {r['episodes']} episodes; failures {r['failures']}"
        )
    results["select_action"] = select_action_latency(args.checkpoint)
    print(f"select_action: {results['select_action']['mean_ms']:.3f} ms mean on one core")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


def _cmd_eval(args) -> int:
    from lcil.evaluation.run import evaluate

    _check_controller(args)
    if args.scenes < 2:
        raise UsageError(f"--scenes must be at least 2 (half sorting, half kitting); got {args.scenes}")
    if args.address and args.backend != "ray":
        raise UsageError("--address needs --backend ray")
    metrics = evaluate(
        Path(args.out),
        scenes=args.scenes,
        first_seed=args.seed,
        policy=args.policy,
        workers=args.workers,
        videos=args.videos,
        progress=not args.quiet,
        backend=args.backend,
        ray_address=args.address,
    )
    o = metrics["overall"]
    print(
        f"task completion {o['task_completion']:.3f} (strict place; thesis-style {o['task_completion_lenient']:.3f}), "
        f"pick {o['pick']:.3f}, place {o['place']:.3f} / strict {o['place_strict']:.3f}, attention {o['attention']:.3f}, "
        f"detection {o['detection']:.4f}, sub-task generation {o['subtask_generation']:.3f}; report in {args.out}/report.md"
    )
    return 0


def _cmd_run(args) -> int:
    import json

    from lcil.evaluation.video import write_video
    from lcil.runner import PolicyController, run_command
    from lcil.sampler import sample_scene

    _check_controller(args)
    seed = args.seed if args.seed is not None else first_satisfying_seed(args.text)
    scene = sample_scene(seed, split="eval")
    controller = "expert" if args.expert else PolicyController(args.policy)
    outcome = run_command(scene, args.text, controller, record=bool(args.video))
    summary = {
        "seed": seed,
        "scene": scene.to_dict()["objects"],
        "command": args.text,
        "completed": outcome.completed,
        "failure": outcome.failure,
        "subtasks": [
            {"text": s.text, "success": s.success, "success_strict": s.success_strict, "steps": s.steps, "reason": s.reason}
            for s in outcome.subtasks
        ],
    }
    print(json.dumps(summary, indent=2))
    if args.video:
        if write_video(outcome, Path(args.video)) is None:
            print("no video: nothing ran (see failure)", file=sys.stderr)
        else:
            print(f"video: {args.video}", file=sys.stderr)
    return 0 if outcome.completed else 1


RUN_SEED_SEARCH = 5000


def first_satisfying_seed(text: str) -> int:
    """The first evaluation scene whose objects the command fits (ground truth, no sim)."""
    from lcil.language.grammar import CommandSyntaxError
    from lcil.language.parser import UnsatisfiableError, parse, spec_objects
    from lcil.sampler import sample_scene

    last = None
    for seed in range(RUN_SEED_SEARCH):
        scene = sample_scene(seed, split="eval")
        try:
            parse(text, spec_objects(scene))
        except CommandSyntaxError as exc:  # no scene helps a command that does not parse
            raise UsageError(str(exc)) from exc
        except UnsatisfiableError as exc:
            last = exc
            continue
        print(f"lcil run: scene seed {seed} (the first evaluation scene the command fits)", file=sys.stderr)
        return seed
    raise UsageError(f"no evaluation scene among seeds 0-{RUN_SEED_SEARCH - 1} fits the command (last reason: {last}); pass --seed")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lcil", description="Language-conditioned imitation learning on LeRobot.")
    sub = parser.add_subparsers(dest="command", required=True)

    rec = sub.add_parser("record", help="record expert demonstrations into a LeRobot dataset (+ MCAP logs)")
    rec.add_argument("--episodes", type=int, default=DEFAULT_EPISODES, help=f"sub-task episodes to add (default {DEFAULT_EPISODES})")
    rec.add_argument("--out", default=str(DEFAULT_OUT), help=f"dataset root (default {DEFAULT_OUT})")
    rec.add_argument("--seed", type=int, default=None, help="first scene seed (default: after the last recorded)")
    rec.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: one per core)")
    rec.add_argument("--repo-id", default=None, help="LeRobot repo id (default: <parent>/<name> of --out)")
    rec.add_argument(
        "--vcodec", default=None, help="video codec: h264 (default) or libsvtav1 (AV1, the default for odd image sides)"
    )
    rec.add_argument("--quiet", action="store_true", help="no progress bar")
    rec.add_argument("--backend", default="local", choices=("local", "ray"), help="worker processes (default) or Ray tasks")
    rec.add_argument("--address", default=None, help="Ray cluster address (with --backend ray; default: start Ray locally)")
    _add_scene_options(rec)
    rec.set_defaults(func=_cmd_record)

    conv = sub.add_parser("convert", help="convert MCAP command logs into a LeRobot dataset")
    conv.add_argument("logs", nargs="+", help="MCAP files or folders of them")
    conv.add_argument("--out", required=True, help="dataset root to create or extend")
    conv.add_argument("--repo-id", default=None)
    conv.add_argument("--vcodec", default=None, help="video codec: h264 (default) or libsvtav1")
    conv.set_defaults(func=_cmd_convert)

    prs = sub.add_parser("parse", help="expand a command into pick / place sub-tasks (JSON on stdout)")
    prs.add_argument("text", help='the command, e.g. "put two blue cups and one red cup in the green bin"')
    prs.add_argument("--scene", help='scene JSON: {"objects": [{"type": "cup", "color": "red"}, ...]}')
    prs.add_argument("--compact", action="store_true", help="one-line JSON")
    prs.set_defaults(func=_cmd_parse)

    det = sub.add_parser("detect", help="detect the objects of a scene and draw them (PNG) for checking")
    det.add_argument("--seed", type=int, default=0, help="scene seed")
    det.add_argument("--split", default="eval", choices=("train", "eval"))
    det.add_argument("--subtasks", type=int, default=0, help="let the expert do this many sub-tasks first")
    det.add_argument("--out", default="outputs/detect")
    _add_scene_options(det)
    det.set_defaults(func=_cmd_detect)

    st = sub.add_parser("setup", help="build the offline language data (tagger models, word vectors)")
    st.add_argument("--quiet", action="store_true")
    st.set_defaults(func=_cmd_setup)

    from lcil.train import DATASET, OUTPUT, Recipe

    tr = sub.add_parser("train", help="train the lcil policy with stock lerobot-train (the make train recipe)")
    tr.add_argument("--dataset", default=str(DATASET))
    tr.add_argument("--output", default=str(OUTPUT))
    tr.add_argument("--episodes", type=int, default=Recipe.episodes, help="record the dataset up to this many episodes")
    tr.add_argument("--steps", type=int, default=Recipe.steps)
    tr.add_argument("--batch-size", type=int, default=Recipe.batch_size)
    tr.add_argument("--lr", type=float, default=Recipe.lr)
    tr.add_argument("--num-workers", type=int, default=Recipe.num_workers)
    tr.add_argument("--device", default="cpu")
    tr.set_defaults(func=_cmd_train)

    ev = sub.add_parser("eval", help="evaluate the hierarchical runner on novel sorting and kitting scenes")
    ev.add_argument("--out", required=True, help="folder for metrics.json, report.md, plots, videos")
    ev.add_argument("--scenes", type=int, default=600, help="scenes, half sorting, half kitting (default 600)")
    ev.add_argument("--seed", type=int, default=0, help="first evaluation scene seed")
    ev.add_argument("--policy", default=None, help="lcil checkpoint (pretrained_model folder)")
    ev.add_argument("--expert", action="store_true", help="drive the FSM with the scripted expert (oracle)")
    ev.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ev.add_argument("--videos", type=int, default=3, help="rollout videos of the first failures")
    ev.add_argument("--quiet", action="store_true")
    ev.add_argument("--backend", default="local", choices=("local", "ray"))
    ev.add_argument("--address", default=None, help="Ray cluster address (with --backend ray)")
    ev.set_defaults(func=_cmd_eval)

    rn = sub.add_parser("run", help="execute one command in a sampled scene")
    rn.add_argument("text", help='e.g. "put two blue cups and one red cup in the green bin"')
    rn.add_argument("--seed", type=int, default=None, help="evaluation scene seed (default: the first scene the command fits)")
    rn.add_argument("--policy", default=None)
    rn.add_argument("--expert", action="store_true")
    rn.add_argument("--video", default=None, help="write a rollout video (mp4) here")
    rn.set_defaults(func=_cmd_run)

    bench = sub.add_parser("bench", help="benchmarks")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    br = bench_sub.add_parser("record", help="sim-only limit vs full recording throughput")
    br.add_argument("--episodes", type=int, default=100)
    br.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    br.add_argument("--json", default=None, help="also write the result as JSON here")
    _add_scene_options(br)
    br.set_defaults(func=_cmd_bench)
    be = bench_sub.add_parser("expert", help="scripted expert sub-task success over many scenes")
    be.add_argument("--scenes", type=int, default=500)
    be.add_argument("--seed", type=int, default=0, help="first scene seed")
    be.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    _add_scene_options(be)
    be.set_defaults(func=_cmd_bench_expert)
    bd = bench_sub.add_parser("detector", help="detection accuracy, IoU and speed against ground truth")
    bd.add_argument("--scenes", type=int, default=600)
    bd.add_argument("--seed", type=int, default=0, help="first scene seed (eval split)")
    bd.add_argument("--out", default="outputs/detector")
    bd.set_defaults(func=_cmd_bench_detector)
    bp = bench_sub.add_parser("policy", help="an lcil checkpoint on single sub-tasks in unseen scenes")
    bp.add_argument("--checkpoint", default=str(OUTPUT / "checkpoints" / "last" / "pretrained_model"))
    bp.add_argument("--tasks", default="LcilPick-v0,LcilPlace-v0")
    bp.add_argument("--episodes", type=int, default=200)
    bp.add_argument("--seed", type=int, default=0, help="first evaluation scene seed")
    bp.add_argument("--batch", type=int, default=10)
    bp.add_argument("--device", default="cpu")
    bp.add_argument("--object-table", default="detector", choices=("detector", "ground_truth"))
    bp.add_argument("--json", default=None)
    bp.set_defaults(func=_cmd_bench_policy)
    bray = bench_sub.add_parser("ray", help="recording throughput: worker processes vs Ray (1 and 2 nodes)")
    bray.add_argument("--episodes", type=int, default=60)
    _add_scene_options(bray)
    bray.set_defaults(func=_cmd_bench_ray)
    bl = bench_sub.add_parser("language", help="tagger accuracy and parse latency")
    bl.add_argument("--commands", type=int, default=2000)
    bl.set_defaults(func=_cmd_bench_language)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from lcil.objects import SceneError
    from lcil.train import TrainError
    from recorders.layout import RecordError

    try:
        return args.func(args)
    except (UsageError, SceneError, RecordError, TrainError) as exc:
        print(f"lcil {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"lcil {args.command}: interrupted; finished commands are logged and will be recovered", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
