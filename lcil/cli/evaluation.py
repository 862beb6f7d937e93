"""``lcil eval`` (600 novel scenes, ``make eval``) and ``lcil run`` (one command)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from lcil.cli.common import UsageError, add_world_options, check_controller, require_checkpoint, require_detector, world_config
from lcil.sim.perturb import PERTURBATIONS

RUN_SEED_SEARCH = 5000


def cmd_eval(args) -> int:
    from lcil.evaluation.metrics import headline
    from lcil.evaluation.run import evaluate

    check_controller(args)
    if args.scenes < 2:
        raise UsageError(f"--scenes must be at least 2 (half sorting, half kitting); got {args.scenes}")
    if args.address and args.backend != "ray":
        raise UsageError("--address needs --backend ray")
    if args.perturb and args.commands != "thesis":
        raise UsageError("--perturb runs on the thesis commands (--commands thesis)")
    world = world_config(args)
    if world.new_objects:
        axes = "+".join(world.axes)
        if args.commands != "thesis":
            raise UsageError(f"--axis {axes} runs the thesis commands (--commands thesis): the natural ones are drawn "
                             "for the thesis's scenes")
        if args.perturb:
            raise UsageError(f"--perturb moves and adds cups: it runs in the thesis world and the look axes, not --axis {axes}")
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
        commands=args.commands,
        perturb=args.perturb,
        recovery=args.recovery == "on",
        on_move=args.on_move,
        world=world,
        detector=detector_choice(args),
    )
    print(f"{headline(metrics)}; report in {args.out}/report.md")
    return 0


def detector_choice(args, shapes: bool | None = None, value: str | None = None, flag: str = "--detector") -> bool | str:
    """``--detector``: True for the hue detector, False for the simulator's ground truth
    ("truth": an oracle detector, every other module as usual), else a trained
    detector's folder (checked: one for scenes with the shapes axis's objects, where
    ``shapes`` or the command's world says so, must have been trained on them).
    ``value`` and ``flag``: another option's choice, read the same way."""
    if shapes is None:
        shapes = hasattr(args, "world") and world_config(args).shapes
    choice = args.detector if value is None else value
    if choice == "truth":
        return False
    if choice == "hue":
        return True  # it reads the shapes where the world holds them (lcil.perception.shape_cues)
    require_detector(choice, flag)
    if shapes:
        from lcil.perception.learned import knows_shapes

        if not knows_shapes(choice):
            raise UsageError(f"{flag} {choice} was trained on cups and bins only: the shapes axis needs "
                             f"the hue detector, one trained with the shapes (lcil train-detector --shapes SHARE) or "
                             f"{flag} truth")
    return choice


def cmd_run(args) -> int:
    from lcil.control.controllers import PolicyController
    from lcil.evaluation.metrics import strict_json
    from lcil.evaluation.scoring import score_command
    from lcil.evaluation.video import write_video
    from lcil.scene.sampler import sample_scene

    from lcil.scene.world import in_world

    check_controller(args)
    world = world_config(args)
    detector = detector_choice(args)
    seed = args.seed if args.seed is not None else first_satisfying_seed(args.text, world)
    if world.new_objects:  # the axis's own objects
        from lcil.scene.sampler import SceneConfig

        scene = sample_scene(seed, SceneConfig(world=world), split="eval")
    else:
        scene = in_world(sample_scene(seed, split="eval"), world)
    controller = "expert" if args.expert else PolicyController(args.policy)
    outcome = score_command(scene, args.text, controller, record=bool(args.video), visual=args.visual, detector=detector)
    print(strict_json({"seed": seed, "scene": scene.to_dict()["objects"], **outcome.to_dict()}, indent=2))
    if args.video:
        if write_video(outcome, Path(args.video)) is None:
            print("no video: nothing ran (see failure)", file=sys.stderr)
        else:
            print(f"video: {args.video}", file=sys.stderr)
    return 0 if outcome.completed else 1


def first_satisfying_seed(text: str, world=None) -> int:
    """The first evaluation scene whose objects the command fits (ground truth, no sim);
    an object axis's objects where ``world`` has one."""
    from lcil.language.grammar import CommandSyntaxError
    from lcil.language.parser import UnsatisfiableError, parse, spec_objects
    from lcil.scene.sampler import SceneConfig, sample_scene

    config = SceneConfig(world=world) if world is not None and world.new_objects else None
    last = None
    for seed in range(RUN_SEED_SEARCH):
        scene = sample_scene(seed, config, split="eval")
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


def register(sub) -> None:
    ev = sub.add_parser("eval", help="evaluate the hierarchical runner on novel sorting and kitting scenes")
    ev.add_argument("--out", required=True, help="folder for metrics.json, report.md, plots, videos")
    ev.add_argument("--scenes", type=int, default=600, help="scenes, half sorting, half kitting (default 600)")
    ev.add_argument("--seed", type=int, default=0, help="first evaluation scene seed")
    ev.add_argument("--policy", default=None, help="lcil checkpoint (pretrained_model folder)")
    ev.add_argument("--expert", action="store_true", help="drive the FSM with the scripted expert (oracle)")
    ev.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ev.add_argument("--videos", type=int, default=3, help="rollout videos of the first failures")
    ev.add_argument("--quiet", action="store_true")
    ev.add_argument(
        "--commands",
        default="thesis",
        choices=("thesis", "natural"),
        help="thesis: the source's sorting and kitting templates (default); natural: commands as people type them, "
        "the constructions in turn (README, language section)",
    )
    ev.add_argument(
        "--perturb", default=None, choices=PERTURBATIONS,
        help="perturb every command in the simulator: displace (the target cup slides 3-8 cm during the approach), "
        "slip (the held cup leaves the hand), bin (the target bin moves 3-8 cm before the place), add (a new cup "
        "appears mid-command), noise (0.01 rad joint-target noise and a one-step delay); seeded, logged per scene",
    )
    ev.add_argument(
        "--recovery", default="off", choices=("on", "off"),
        help="on: the runner re-detects during sub-tasks, retries failed picks, re-picks a slipped cup, re-tries a "
        "place whose cup missed the bin and re-expands a command that can grow (metrics add first-attempt figures "
        "and the retries); off (default): the thesis's open-loop FSM",
    )
    ev.add_argument(
        "--on-move", default="restart", choices=("restart", "follow"),
        help="with --recovery on, when a cup the pick may be going for is seen to move during the approach: restart "
        "(default: stop, back home, pick again from a fresh look) or follow (the policy gets the updated table and "
        "the primitive goes on from the current state)",
    )
    add_world_options(ev)
    ev.add_argument(
        "--detector", default="hue",
        help="hue (the colour detector, default), truth (the simulator's ground-truth tables: an oracle detector) "
        "or the folder of a detector trained with lcil train-detector",
    )
    ev.add_argument("--backend", default="local", choices=("local", "ray"))
    ev.add_argument("--address", default=None, help="Ray cluster address (with --backend ray)")
    ev.set_defaults(func=cmd_eval)

    rn = sub.add_parser("run", help="execute one command in a sampled scene")
    rn.add_argument("text", help='e.g. "put two blue cups and one red cup in the green bin"')
    rn.add_argument("--seed", type=int, default=None, help="evaluation scene seed (default: the first scene the command fits)")
    rn.add_argument("--policy", default=None)
    rn.add_argument("--expert", action="store_true")
    rn.add_argument("--video", default=None, help="write a rollout video (mp4) here")
    rn.add_argument("--visual", default="low", choices=("low", "full"), help="the Panda's visual model in the video")
    rn.add_argument("--detector", default="hue", help="as for lcil eval: hue (default), truth, or a trained detector's folder")
    add_world_options(rn)
    rn.set_defaults(func=cmd_run)


def _choose(listed: str, known, what: str) -> tuple[str, ...]:
    """A comma-separated list of ``what`` names, each one of ``known`` (or a UsageError naming it)."""
    names = tuple(listed.split(","))
    unknown = [n for n in names if n not in known]
    if unknown:
        raise UsageError(f"unknown {what} {unknown[0]!r}; choose from {', '.join(known)}")
    return names


def _check_sweep_scenes(scenes: int) -> None:
    if scenes < 2:
        raise UsageError(f"--scenes must be at least 2 (half sorting, half kitting); got {scenes}")


def cmd_bench_perturb(args) -> int:
    """Every perturbation (and the unperturbed world) x runner, as ``lcil eval`` runs in
    ``<out>/<perturbation>/<runner>/``; finished cells are kept (the sweep resumes), and
    the table goes to ``<out>/table.md``."""
    from lcil.evaluation import perturb_table as pt
    from lcil.evaluation.metrics import headline
    from lcil.evaluation.run import evaluate

    names = tuple(args.runners.split(","))
    for name in names:
        try:
            pt.runner(name)
        except ValueError as exc:
            raise UsageError(str(exc)) from exc
    if any(not pt.runner(n).expert for n in names) and not args.policy:
        raise UsageError("the lcil runners need --policy (a pretrained_model folder); or pass --runners expert,expert-recovery")
    if args.policy:
        require_checkpoint(args.policy, "--policy")
    rows = _choose(args.perturbations, pt.ROWS, "perturbation")
    _check_sweep_scenes(args.scenes)
    out = Path(args.out)
    for p in rows:
        for name in names:
            r = pt.runner(name)
            controller = "expert" if r.expert else str(args.policy)
            if pt.done(out, p, name, args.scenes, args.seed, controller, args.on_move if r.recovery else None):
                continue
            metrics = evaluate(
                pt.cell_dir(out, p, name), scenes=args.scenes, first_seed=args.seed,
                policy=None if r.expert else args.policy, workers=args.workers, videos=0,
                progress=not args.quiet, perturb=None if p == "none" else p, recovery=r.recovery,
                on_move=args.on_move,
            )
            print(f"{p} / {name}: {headline(metrics)}", file=sys.stderr)
    text = pt.table(out, names)
    (out / "table.md").write_text(text)
    print(text)
    return 0


def cmd_bench_worlds(args) -> int:
    """The thesis world and each varied axis x runner, as ``lcil eval`` runs in
    ``<out>/<world>/<runner>/``; finished cells are kept (the sweep resumes); the table
    goes to ``<out>/table.md``, the plot to ``<out>/completion_by_world.png``."""
    import json

    from lcil.evaluation import world_table as wt
    from lcil.evaluation.metrics import headline
    from lcil.evaluation.perturb_table import same_controller
    from lcil.evaluation.run import evaluate

    runners = _choose(args.runners, wt.RUNNERS, "runner")
    if "lcil" in runners:
        if not args.policy:
            raise UsageError("the lcil runner needs --policy (a pretrained_model folder); or pass --runners expert")
        require_checkpoint(args.policy, "--policy")
    rows = _choose(args.worlds, wt.ROWS, "world row")
    _check_sweep_scenes(args.scenes)
    # The look rows (and the thesis row) read through --detector; the object rows, whose
    # looks are the thesis world's, through --object-detector; the all row, the looks
    # and the objects at once, through --all-detector (default --detector), which must
    # then know the shapes.
    looks = [r for r in rows if not wt.object_row(r) and r != "all"]
    objects = [r for r in rows if wt.object_row(r)]
    detectors = {}
    if looks:
        detectors.update(dict.fromkeys(looks, detector_choice(args, shapes=False)))
    if "all" in rows:
        flag = "--all-detector" if args.all_detector else "--detector"
        detectors["all"] = detector_choice(args, shapes=True, value=args.all_detector or args.detector, flag=flag)
    if objects:
        detectors.update(dict.fromkeys(objects, detector_choice(args, shapes="shapes" in objects, value=args.object_detector,
                                                                flag="--object-detector")))
    from lcil.perception.select import detector_name as name_of

    out = Path(args.out)
    for row in rows:
        for r in runners:
            controller = "expert" if r == "expert" else str(args.policy)
            path = wt.cell_dir(out, row, r) / "metrics.json"
            if path.exists():
                m = json.loads(path.read_text())
                same = (m.get("scenes") == args.scenes and m.get("first_seed") == args.seed
                        and m.get("detector", "hue") == name_of(detectors[row]))
                if same and same_controller(m.get("controller"), controller):
                    continue
            metrics = evaluate(wt.cell_dir(out, row, r), scenes=args.scenes, first_seed=args.seed,
                               policy=None if r == "expert" else args.policy, workers=args.workers, videos=0,
                               progress=not args.quiet, world=wt.world_of(row), detector=detectors[row])
            print(f"{row} / {r}: {headline(metrics)}", file=sys.stderr)
    text = wt.table(out, runners)
    (out / "table.md").write_text(text)
    wt.plot(out, runners, out / "completion_by_world.png")
    print(text)
    return 0


def register_bench(bench_sub) -> None:
    """``lcil eval`` is the benchmark of one world; ``perturb`` sweeps the perturbations,
    ``worlds`` the world axes."""
    from lcil.evaluation.world_table import ROWS as WORLD_ROWS
    from lcil.evaluation.world_table import RUNNERS as WORLD_RUNNERS

    bw = bench_sub.add_parser("worlds", help="the world table: the thesis world and each varied axis x runner, same scenes")
    bw.add_argument("--out", default="outputs/eval/worlds", help="sweep folder (one lcil eval run per cell)")
    bw.add_argument("--policy", default=None, help="lcil checkpoint (pretrained_model folder)")
    bw.add_argument("--scenes", type=int, default=600, help="scenes per cell, half sorting, half kitting (default 600)")
    bw.add_argument("--seed", type=int, default=0, help="first evaluation scene seed")
    bw.add_argument("--worlds", default=",".join(WORLD_ROWS), help=f"comma-separated, from {', '.join(WORLD_ROWS)}")
    bw.add_argument("--runners", default=",".join(WORLD_RUNNERS), help=f"comma-separated, from {', '.join(WORLD_RUNNERS)}")
    bw.add_argument("--detector", default="hue", help="as for lcil eval: the thesis row's and the look axes' rows' "
                    "(and the all row's, without --all-detector)")
    bw.add_argument("--all-detector", default=None,
                    help="the all row's (every axis: the looks and the shapes at once; a detector trained with the shapes, "
                    "lcil train-detector --shapes SHARE; default --detector)")
    bw.add_argument("--object-detector", default="hue",
                    help="the object axes' rows' (shapes, crowd: the thesis world's looks, which the hue detector reads, "
                    "shapes included; default hue)")
    bw.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    bw.add_argument("--quiet", action="store_true")
    bw.set_defaults(func=cmd_bench_worlds)

    from lcil.evaluation.perturb_table import ROWS, RUNNER_NAMES

    bp = bench_sub.add_parser("perturb", help="the perturbation table: every perturbation x runner on the same scenes")
    bp.add_argument("--out", default="outputs/eval/perturb", help="sweep folder (one lcil eval run per cell)")
    bp.add_argument("--policy", default=None, help="lcil checkpoint (pretrained_model folder)")
    bp.add_argument("--scenes", type=int, default=600, help="scenes per cell, half sorting, half kitting (default 600)")
    bp.add_argument("--seed", type=int, default=0, help="first evaluation scene seed")
    bp.add_argument("--perturbations", default=",".join(ROWS), help=f"comma-separated, from {', '.join(ROWS)}")
    bp.add_argument("--runners", default=",".join(RUNNER_NAMES), help=f"comma-separated, from {', '.join(RUNNER_NAMES)}")
    bp.add_argument("--on-move", default="restart", choices=("restart", "follow"), help="as for lcil eval")
    bp.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    bp.add_argument("--quiet", action="store_true")
    bp.set_defaults(func=cmd_bench_perturb)
