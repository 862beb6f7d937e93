"""``lcil detect`` and ``lcil bench detector``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from lcil.cli.common import UsageError, add_scene_options, add_world_options, demo_settings, require_detector


def cmd_detect(args) -> int:
    from PIL import Image

    from lcil.evaluation.detection_bench import snapshot
    from lcil.perception.detector import draw
    from lcil.scene.objects import DEFAULT_SIZE

    from lcil.cli.evaluation import detector_choice

    if args.detector == "truth":
        raise UsageError("lcil detect shows what a detector finds: --detector hue or a trained detector's folder")
    detector = detector_choice(args)  # a cups-and-bins network is refused on the shapes axis
    shot = snapshot(args.seed, demo_settings(args, split=args.split), args.subtasks, detector)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"detect-{args.split}-{args.seed}" + (f"-after{len(shot.subtasks_done)}" if shot.subtasks_done else "")
    Image.fromarray(draw(shot.image, shot.detections)).save(out / f"{stem}.png")
    Image.fromarray(shot.image).save(out / f"{stem}-raw.png")
    (out / f"{stem}.json").write_text(
        json.dumps(
            {
                "command": shot.command,
                "subtasks_done": shot.subtasks_done,
                "detections": [
                    # size: as measured, or the type's default where the detector
                    # measures none (as the table reads it); yaw: radians, a block's.
                    {"slot": k, "type": d.type, "color": d.color, "bbox": d.bbox, "point": d.point,
                     "size": d.size or DEFAULT_SIZE[d.type], "yaw": d.yaw}
                    for k, d in enumerate(shot.detections)
                ],
                "ground_truth": [
                    {"type": o.spec.type, "color": o.spec.color, "bbox": o.bbox.tolist(), "size": o.spec.size, "yaw": o.yaw}
                    for o in shot.truth
                ],
                "object_table": shot.object_table.tolist(),
            },
            indent=2,
        )
    )
    print(f"{len(shot.detections)} objects detected ({len(shot.truth)} on the table); wrote {out / (stem + '.png')}")
    return 0


def cmd_bench_detector(args) -> int:
    from lcil.evaluation.detection_bench import benchmark, check_learned_reads, markdown, world_benchmark, world_markdown, world_rows

    if args.learned is not None:
        require_detector(args.learned, "--learned")
    if args.world == "varied":  # the thesis world, then each axis (or the one asked for)
        axes = None if args.axis is None else (args.axis,)
        try:
            check_learned_reads(args.learned, world_rows(axes, args.learned))
        except ValueError as e:
            raise UsageError(f"--learned {e}") from None
        result = world_benchmark(args.scenes, Path(args.out), first_seed=args.seed, axes=axes, learned=args.learned,
                                 log=lambda line: print(line, file=sys.stderr, flush=True))
        print(world_markdown(result))
        print(f"metrics.json and per_class.md (found and false positives per class and axis) in {args.out}")
        return 0
    if args.axis is not None:
        raise UsageError(f"--axis {args.axis} needs --world varied (the thesis world varies nothing)")
    if args.learned is not None:
        raise UsageError("--learned compares detectors world by world: use it with --world varied")
    print(markdown(benchmark(args.scenes, Path(args.out), first_seed=args.seed)))
    print(f"confusion matrices and metrics.json in {args.out}")
    return 0


def cmd_train_detector(args) -> int:
    from lcil.perception.learned import WEIGHTS_FILE
    from lcil.training.detector import DetectorRecipe, train_detector

    out = Path(args.out)
    if (out / WEIGHTS_FILE).exists():
        raise UsageError(f"{out} already holds a trained detector; choose another --out (or remove it)")
    for name in ("scenes", "steps", "batch_size"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be at least 1; got {getattr(args, name)}")
    if args.scale not in (1, 2, 4):
        raise UsageError(f"--scale shrinks the camera's 240x320 image by 1, 2 or 4 before the network; got {args.scale}")
    if args.crop < 16:
        raise UsageError(f"--crop must be at least 16 pixels (the network's input is shrunk 8 times); got {args.crop}")
    if not 0.0 <= args.shapes <= 0.8:
        raise UsageError(f"--shapes is a share of the scenes in [0, 0.8] (a fifth are the thesis world's); got {args.shapes}")
    recipe = DetectorRecipe(scenes=args.scenes, steps=args.steps, batch_size=args.batch_size, width=args.width,
                            workers=args.workers, seed=args.seed, shapes=args.shapes, scale=args.scale, crop=args.crop)
    if args.frames:
        from lcil.training.detector import check_frames

        if not Path(args.frames).is_file():
            raise UsageError(f"--frames {args.frames}: no such file")
        try:
            check_frames(Path(args.frames), recipe)
        except (ValueError, KeyError, OSError) as exc:
            raise UsageError(f"--frames: {exc}") from exc
    folder = train_detector(recipe, out, progress=not args.quiet, frames=args.frames)
    print(f"trained detector: {folder}")
    return 0


def register(sub) -> None:
    import os

    from lcil.training.detector import DetectorRecipe

    td = sub.add_parser("train-detector", help="train the learned detector on simulator-labelled images of varied worlds")
    td.add_argument("--out", default="outputs/detector", help="folder for detector.pt and detector.json")
    td.add_argument("--scenes", type=int, default=DetectorRecipe.scenes, help="training scenes (two frames each)")
    td.add_argument("--steps", type=int, default=DetectorRecipe.steps)
    td.add_argument("--batch-size", type=int, default=DetectorRecipe.batch_size)
    td.add_argument("--width", type=int, default=DetectorRecipe.width, help="channels of the network's first stage")
    td.add_argument("--scale", type=int, default=DetectorRecipe.scale,
                    help=f"the camera image is shrunk by this factor for the network (default {DetectorRecipe.scale})")
    td.add_argument("--crop", type=int, default=DetectorRecipe.crop,
                    help=f"side of the training crops at the network's input size (default {DetectorRecipe.crop})")
    td.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes rendering the images")
    td.add_argument("--seed", type=int, default=DetectorRecipe.seed)
    td.add_argument("--shapes", type=float, default=DetectorRecipe.shapes,
                    help="share of the scenes holding the shapes axis's objects, which the network then labels too "
                    f"(default {DetectorRecipe.shapes}: cups and bins only; the shapes axis's detector: --shapes 0.3 --scenes 1400)")
    td.add_argument("--frames", default=None,
                    help="frames.npz rendered by an earlier run for the same --scenes (skips the rendering)")
    td.add_argument("--quiet", action="store_true")
    td.set_defaults(func=cmd_train_detector)

    det = sub.add_parser("detect", help="detect the objects of a scene and draw them (PNG) for checking")
    det.add_argument("--seed", type=int, default=0, help="scene seed")
    det.add_argument("--split", default="eval", choices=("train", "eval"))
    det.add_argument("--subtasks", type=int, default=0, help="let the expert do this many sub-tasks first")
    det.add_argument("--out", default="outputs/detect")
    det.add_argument("--detector", default="hue", help="hue (default) or a trained detector's folder (lcil train-detector)")
    add_scene_options(det)
    det.set_defaults(func=cmd_detect)


def register_bench(bench_sub) -> None:
    bd = bench_sub.add_parser("detector", help="detection accuracy, IoU and speed against ground truth")
    bd.add_argument("--scenes", type=int, default=600)
    bd.add_argument("--seed", type=int, default=0, help="first scene seed (eval split)")
    bd.add_argument("--out", default="outputs/detector")
    add_world_options(bd)
    bd.add_argument("--learned", default=None, help="a trained detector's folder (lcil train-detector), scored beside the hue detector, with the depth image and without it")
    bd.set_defaults(func=cmd_bench_detector)
