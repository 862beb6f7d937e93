"""The ``lcil`` command line, on top of the library and the recorders: one module per group.

``record`` (record, convert, recording benchmarks), ``language`` (parse, setup),
``perception`` (detect), ``policy`` (train), ``evaluation`` (eval, run). Heavy
modules (MuJoCo, LeRobot, torch) are imported inside the handlers, so
``lcil --help`` and input errors answer at once.
"""

from __future__ import annotations

import argparse
import os
import sys

from lcil.cli import evaluation, language, perception, policy, record
from lcil.cli.common import UsageError

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # never reach for the Hub

GROUPS = (record, language, perception, policy, evaluation)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lcil", description="Language-conditioned imitation learning on LeRobot.")
    sub = parser.add_subparsers(dest="command", required=True)
    for group in GROUPS:
        group.register(sub)
    bench = sub.add_parser("bench", help="benchmarks (results go into BENCHMARKS.md)")
    bench_sub = bench.add_subparsers(dest="bench", required=True)
    for group in GROUPS:
        group.register_bench(bench_sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from lcil.evaluation.precision_bench import PrecisionBenchError
    from lcil.scene.objects import SceneError
    from lcil.training.recipe import TrainError
    from recorders.layout import RecordError

    try:
        return args.func(args)
    except (UsageError, SceneError, RecordError, TrainError, PrecisionBenchError) as exc:
        print(f"lcil {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"lcil {args.command}: interrupted; finished commands are logged and will be recovered", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
