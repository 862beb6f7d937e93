"""What several command groups share: the usage error, scene options, checkpoint checks."""

from __future__ import annotations

import argparse
from pathlib import Path


class UsageError(ValueError):
    """Bad command-line input."""


def parse_range(text: str, what: str) -> tuple[int, int]:
    try:
        parts = [int(p) for p in text.split("-")]
    except ValueError:
        raise UsageError(f"--{what} takes a number or a range such as 1-4; got {text!r}") from None
    if len(parts) == 1:
        return parts[0], parts[0]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise UsageError(f"--{what} takes a number or a range such as 1-4; got {text!r}")


def parse_colors(text: str) -> tuple[str, ...]:
    return tuple(c.strip().lower() for c in text.split(",") if c.strip())


def parse_image_size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--image-size takes HEIGHTxWIDTH such as 240x320; got {text!r}") from None
    return h, w


def add_scene_options(p: argparse.ArgumentParser) -> None:
    from lcil.scene.sampler import RECORD_PREFILL

    g = p.add_argument_group("scene")
    g.add_argument("--cups", default="1-4", help="cups per scene, a number or MIN-MAX (default 1-4)")
    g.add_argument("--bins", default="1-3", help="bins per scene, a number or MIN-MAX (default 1-3)")
    g.add_argument("--max-objects", type=int, default=6, help="most objects in one scene (default 6)")
    g.add_argument("--cup-colors", default="red,green,blue,yellow", help="comma-separated cup colours")
    g.add_argument("--bin-colors", default="red,green,blue,yellow", help="comma-separated bin colours")
    g.add_argument(
        "--prefill",
        type=float,
        default=RECORD_PREFILL,
        help=f"chance that each bin starts with 1-3 cups already in it (default {RECORD_PREFILL:g}: empty bins, the thesis's scenes)",
    )
    add_world_options(g)
    g.add_argument("--image-size", default="240x320", help="top camera HEIGHTxWIDTH (up to 320x569, the thesis's)")
    g.add_argument("--fps", type=int, default=10, help="control and frame rate (default 10)")
    g.add_argument(
        "--visual",
        default="low",
        choices=("low", "full"),
        help="the Panda's visual model: low-poly meshes (default, ~3x cheaper to render on a CPU) or the full ones",
    )
    g.add_argument(
        "--labels",
        default="varied",
        choices=("varied", "canonical"),
        help="sub-task instructions: varied wordings (default) or only the canonical one",
    )


def add_camera_option(p) -> None:
    from lcil.sim.views import VIEWS

    p.add_argument(
        "--cameras", default="",
        help=f"extra camera views recorded as video beside the top one, comma-separated from {', '.join(VIEWS)} "
        "(a wrist camera on the hand, a front view across the table); default none",
    )


def parse_cameras(text: str) -> tuple[str, ...]:
    from lcil.sim.views import check_views

    try:
        return check_views(v.strip().lower() for v in text.split(",") if v.strip())
    except ValueError as exc:
        raise UsageError(f"--cameras: {exc}") from None


def add_world_options(p) -> None:
    from lcil.scene.world import AXIS_CHOICES, WORLDS

    p.add_argument(
        "--world", default="thesis", choices=WORLDS,
        help="how scenes look: thesis (one light, a grey table, the nominal camera, no clutter; default) or varied "
        "(lighting, table, camera and clutter randomised per scene, colour shades jittered)",
    )
    p.add_argument(
        "--axis", default=None, choices=AXIS_CHOICES,
        help="with --world varied, randomise only this axis, or the look axes together on the thesis's objects "
        "(looks); default all: the looks, the shapes and the crowd",
    )


def world_config(args):
    """The :class:`~lcil.scene.world.WorldConfig` of ``--world`` and ``--axis``."""
    from lcil.scene.objects import SceneError
    from lcil.scene.world import WorldConfig

    try:
        return WorldConfig.preset(args.world, args.axis)
    except SceneError as exc:
        raise UsageError(str(exc)) from None


def demo_settings(args, split: str = "train"):
    """The :class:`~lcil.demos.rollout.DemoSettings` the scene options describe."""
    from lcil.demos.rollout import DemoSettings
    from lcil.scene.sampler import SceneConfig
    from lcil.sim.table_top import CameraConfig

    min_cups, max_cups = parse_range(args.cups, "cups")
    min_bins, max_bins = parse_range(args.bins, "bins")
    scene = SceneConfig(
        min_cups=min_cups,
        max_cups=max_cups,
        min_bins=min_bins,
        max_bins=max_bins,
        max_objects=args.max_objects,
        cup_colors=parse_colors(args.cup_colors),
        bin_colors=parse_colors(args.bin_colors),
        prefill=args.prefill,
        world=world_config(args),
    )
    h, w = parse_image_size(args.image_size)
    if args.fps < 1 or 500 % args.fps:
        raise UsageError(f"--fps must divide the 500 Hz physics rate (e.g. 5, 10, 20, 25, 50); got {args.fps}")
    return DemoSettings(
        scene=scene, camera=CameraConfig(height=h, width=w), fps=args.fps, split=split, labels=args.labels, visual=args.visual,
        cameras=parse_cameras(getattr(args, "cameras", "") or ""),
    )


def require_checkpoint(path: str, flag: str) -> None:
    if not (Path(path) / "config.json").is_file():
        raise UsageError(f"{flag} {path}: no checkpoint there (expected config.json); run make train first")


def require_detector(path: str, flag: str) -> None:
    from lcil.perception.learned import CONFIG_FILE, WEIGHTS_FILE

    if not ((Path(path) / WEIGHTS_FILE).is_file() and (Path(path) / CONFIG_FILE).is_file()):
        raise UsageError(f"{flag} {path}: no trained detector there (expected {WEIGHTS_FILE} and {CONFIG_FILE}); "
                         "run lcil train-detector first")


def check_controller(args) -> None:
    """``--policy PATH`` or ``--expert``, exactly one, and the checkpoint must be there."""
    if args.expert == bool(args.policy):
        raise UsageError("give exactly one of --policy PATH or --expert")
    if args.policy:
        require_checkpoint(args.policy, "--policy")
