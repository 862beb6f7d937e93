"""``lcil parse``, ``lcil setup`` and ``lcil bench language``."""

from __future__ import annotations

import json
import sys
from pathlib import Path


def cmd_parse(args) -> int:
    from lcil.language.parser import ParseError, load_scene, parse

    try:
        scene = load_scene(Path(args.scene)) if args.scene else []
        subtasks = parse(args.text, scene)
    except ParseError as exc:
        print(f"lcil parse: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({"subtasks": [s.to_json() for s in subtasks]}, indent=None if args.compact else 2))
    return 0


def cmd_setup(args) -> int:
    from lcil.language.setup_data import setup

    setup(quiet=args.quiet)
    return 0


def cmd_bench_language(args) -> int:
    from lcil.language.bench import command_sets_table, latency_table, tag_accuracy_table

    print(tag_accuracy_table(args.commands))
    print()
    print(latency_table(args.commands))
    print()
    handwritten = Path(args.handwritten)
    print(command_sets_table(args.scenes, handwritten if handwritten.is_file() else None))
    return 0


def register(sub) -> None:
    prs = sub.add_parser("parse", help="expand a command into pick / place sub-tasks (JSON on stdout)")
    prs.add_argument("text", help='the command, e.g. "put two blue cups and one red cup in the green bin"')
    prs.add_argument("--scene", help='scene JSON: {"objects": [{"type": "cup", "color": "red"}, ...]}')
    prs.add_argument("--compact", action="store_true", help="one-line JSON")
    prs.set_defaults(func=cmd_parse)

    st = sub.add_parser("setup", help="build the offline language data (tagger models, word vectors)")
    st.add_argument("--quiet", action="store_true")
    st.set_defaults(func=cmd_setup)


def register_bench(bench_sub) -> None:
    bl = bench_sub.add_parser("language", help="tagger accuracy, parse latency and both command sets' scores")
    bl.add_argument("--commands", type=int, default=2000)
    bl.add_argument("--scenes", type=int, default=300, help="training scenes for the generated natural commands")
    bl.add_argument(
        "--handwritten",
        default="tests/language/data/handwritten_commands.txt",
        help="the hand-written command set (skipped where the file is missing)",
    )
    bl.set_defaults(func=cmd_bench_language)
