"""``lcil record``, ``lcil convert`` and the recording benchmarks."""

from __future__ import annotations

import os
import shlex
import sys
from pathlib import Path

from lcil.cli.common import add_camera_option, add_scene_options, demo_settings
from recorders.mcap_formats import DEFAULT_LOG_ENCODING, LOG_ENCODINGS

DEFAULT_OUT = Path("datasets/lcil/pick_place")
DEFAULT_EPISODES = 200
EPISODE_FORMS = ("subtask", "command")  # recorders.lerobot_sink.EPISODE_FORMS, without importing LeRobot for --help
EPISODE_HELP = (
    "what one LeRobot episode is: a sub-task (task = its instruction) or a whole command (task = the command, "
    "with LeRobot language_persistent annotations: plan, sub-tasks at their start, paraphrases); "
    "default: the existing dataset's form, else subtask"
)


def cmd_record(args) -> int:
    from recorders.record import RecordRequest, record

    request = RecordRequest(
        out=Path(args.out),
        episodes=args.episodes,
        seed=args.seed,
        workers=args.workers,
        settings=demo_settings(args),
        repo_id=args.repo_id,
        vcodec=args.vcodec,
        log_images=args.log_images,
        log_encoding=args.log_encoding,
        progress=not args.quiet,
        argv="lcil " + shlex.join(sys.argv[1:]),
        backend=args.backend,
        ray_address=args.address,
        episode_form=args.episode,
    )
    print(record(request).text(request.out))
    return 0


def cmd_convert(args) -> int:
    from recorders.convert import convert

    n = convert([Path(p) for p in args.logs], Path(args.out), repo_id=args.repo_id, vcodec=args.vcodec, form=args.episode)
    print(f"converted {n} episodes into {args.out}")
    return 0


def cmd_card(args) -> int:
    from recorders.card import regenerate_card

    print(f"wrote {regenerate_card(Path(args.dataset), args.repo_id)}")
    return 0


def cmd_bench_logs(args) -> int:
    from lcil.evaluation.metrics import strict_json
    from recorders.log_bench import bench_logs, markdown

    result = bench_logs(episodes=args.episodes, workers=args.workers, settings=demo_settings(args))
    print(markdown(result))
    if args.json:
        Path(args.json).write_text(strict_json(result, indent=2))
    return 0


def cmd_bench_record(args) -> int:
    from recorders.bench import bench_record

    result = bench_record(
        episodes=args.episodes, workers=args.workers, settings=demo_settings(args), json_out=args.json, log_encoding=args.log_encoding
    )
    print(result.markdown())
    return 0


def cmd_bench_expert(args) -> int:
    from recorders.bench import bench_expert

    result = bench_expert(scenes=args.scenes, workers=args.workers, first_seed=args.seed, settings=demo_settings(args))
    print(result.markdown())
    return 0 if result.success_rate >= 0.99 else 1


def cmd_bench_ray(args) -> int:
    from recorders.bench import bench_ray, ray_markdown

    print(ray_markdown(bench_ray(episodes=args.episodes, settings=demo_settings(args))))
    return 0


def register(sub) -> None:
    rec = sub.add_parser("record", help="record expert demonstrations into a LeRobot dataset (+ MCAP logs)")
    rec.add_argument(
        "--episodes", type=int, default=DEFAULT_EPISODES,
        help=f"LeRobot episodes to add: sub-tasks, or whole commands with --episode command (default {DEFAULT_EPISODES})",
    )
    rec.add_argument("--episode", default=None, choices=EPISODE_FORMS, help=EPISODE_HELP)
    rec.add_argument("--out", default=str(DEFAULT_OUT), help=f"dataset root (default {DEFAULT_OUT})")
    rec.add_argument("--seed", type=int, default=None, help="first scene seed (default: after the last recorded)")
    rec.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: one per core)")
    rec.add_argument("--repo-id", default=None, help="LeRobot repo id (default: <parent>/<name> of --out)")
    rec.add_argument(
        "--vcodec", default=None, help="video codec: h264 (default) or libsvtav1 (AV1, the default for odd image sides)"
    )
    rec.add_argument(
        "--log-images", default=None, choices=("h264", "raw"),
        help="the MCAP logs' camera channel: h264 (default; raw for odd image sides) or raw rgb8 (lossless)",
    )
    rec.add_argument(
        "--log-encoding", default=DEFAULT_LOG_ENCODING, choices=LOG_ENCODINGS,
        help=f"the MCAP logs' messages: ros2 (CDR, what ROS 2 readers and outside graders decode) or json "
        f"(Foxglove's JSON schemas); default {DEFAULT_LOG_ENCODING}",
    )
    rec.add_argument("--quiet", action="store_true", help="no progress bar")
    rec.add_argument("--backend", default="local", choices=("local", "ray"), help="worker processes (default) or Ray tasks")
    rec.add_argument("--address", default=None, help="Ray cluster address (with --backend ray; default: start Ray locally)")
    add_scene_options(rec)
    add_camera_option(rec)
    rec.set_defaults(func=cmd_record)

    conv = sub.add_parser("convert", help="convert MCAP command logs into a LeRobot dataset")
    conv.add_argument("logs", nargs="+", help="MCAP files or folders of them")
    conv.add_argument("--out", required=True, help="dataset root to create or extend")
    conv.add_argument("--repo-id", default=None)
    conv.add_argument("--vcodec", default=None, help="video codec: h264 (default) or libsvtav1")
    conv.add_argument("--episode", default=None, choices=EPISODE_FORMS, help=EPISODE_HELP)
    conv.set_defaults(func=cmd_convert)

    card = sub.add_parser("card", help="(re)write a dataset's card, README.md, e.g. after a LeRobot tool rewrote the dataset")
    card.add_argument("dataset", help="dataset root")
    card.add_argument("--repo-id", default=None, help="LeRobot repo id (default: <parent>/<name> of the root)")
    card.set_defaults(func=cmd_card)


def register_bench(bench_sub) -> None:
    br = bench_sub.add_parser("record", help="sim-only limit vs full recording throughput")
    br.add_argument("--episodes", type=int, default=100)
    br.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    br.add_argument("--json", default=None, help="also write the result as JSON here")
    br.add_argument("--log-encoding", default=DEFAULT_LOG_ENCODING, choices=LOG_ENCODINGS, help="the MCAP logs' messages")
    add_scene_options(br)
    add_camera_option(br)
    br.set_defaults(func=cmd_bench_record)

    be = bench_sub.add_parser("expert", help="scripted expert sub-task success over many scenes")
    be.add_argument("--scenes", type=int, default=500)
    be.add_argument("--seed", type=int, default=0, help="first scene seed")
    be.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    add_scene_options(be)
    be.set_defaults(func=cmd_bench_expert)

    bl = bench_sub.add_parser("logs", help="MCAP log size and loss: H.264 against raw camera frames")
    bl.add_argument("--episodes", type=int, default=60)
    bl.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    bl.add_argument("--json", default=None, help="also write the result as JSON here")
    add_scene_options(bl)
    bl.set_defaults(func=cmd_bench_logs)

    bray = bench_sub.add_parser("ray", help="recording throughput: worker processes vs Ray (1 and 2 nodes)")
    bray.add_argument("--episodes", type=int, default=60)
    add_scene_options(bray)
    bray.set_defaults(func=cmd_bench_ray)
