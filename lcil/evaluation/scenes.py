"""The evaluation's scenes and commands (thesis 4.1.2).

Scenes come from the evaluation split (their own random stream, so no seed
repeats a training scene); the first half of the seeds get a sorting command, the
second half a kitting command, each drawn at random among the commands the scene
can satisfy.

With natural commands (``lcil eval --commands natural``) the scenes take turns over
the constructions of :mod:`lcil.language.natural`; where a scene cannot have the
construction's command (two destinations need two bins), the next scene seed of the
same residue is tried, so every seed stays unique.
"""

from __future__ import annotations

import numpy as np

from lcil.language import natural
from lcil.scene.commands import Command, draw_command
from lcil.scene.objects import SceneSpec
from lcil.scene.sampler import SPLITS, SceneConfig, sample_scene
from lcil.scene.world import WorldConfig, in_world

DEFAULT_SCENES = 600


def scene_plan(scenes: int, first_seed: int = 0) -> list[tuple[int, str]]:
    """(seed, command kind) per evaluation scene: half sorting, then half kitting."""
    half = scenes // 2
    return [(first_seed + k, "sorting" if k < half else "kitting") for k in range(scenes)]


NATURAL = "natural/"  # a plan entry "natural/by_colour": that construction's command
COMMAND_SETS = ("thesis", "natural")
_SEARCH = 200  # scene seeds tried per natural entry


def natural_plan(scenes: int, first_seed: int = 0) -> list[tuple[int, str]]:
    """(seed, "natural/CONSTRUCTION") per scene, the constructions in turn."""
    plan = []
    for k in range(scenes):
        construction = natural.CONSTRUCTIONS[k % len(natural.CONSTRUCTIONS)]
        for j in range(_SEARCH):
            seed = first_seed + k + j * scenes
            if _natural(seed, construction)[1] is not None:
                plan.append((seed, NATURAL + construction))
                break
        else:
            raise RuntimeError(f"no evaluation scene among {_SEARCH} fits a {construction!r} command")
    return plan


def _natural(seed: int, construction: str):
    scene = sample_scene(seed, split="eval")
    index = natural.CONSTRUCTIONS.index(construction)
    rng = np.random.default_rng(np.random.SeedSequence([seed, SPLITS["eval"], 3, index]))
    return scene, natural.draw(scene, rng, construction)


def command_for(seed: int, kind: str, world: WorldConfig | None = None) -> tuple[SceneSpec, Command | natural.NaturalCommand]:
    """Evaluation scene ``seed`` and the ``kind`` command drawn for it.

    ``kind`` is "sorting" or "kitting" (the thesis's templates) or a natural plan
    entry ("natural/exclusion"). ``world``: how the scene looks (None: the thesis
    world); a look axis changes neither the layout nor the command, an object axis
    (shapes, crowd) puts its own objects on the table (and so draws the command for them).
    """
    if world is not None and world.new_objects:  # the axis's own objects, looks and all
        return _command_for(seed, kind, world)
    scene, command = _command_for(seed, kind)
    return (scene if world is None else in_world(scene, world)), command


def _command_for(seed: int, kind: str, objects_world: WorldConfig | None = None):
    if kind.startswith(NATURAL):
        if objects_world is not None:
            raise ValueError("natural commands are drawn for the thesis's scenes: an object axis takes the thesis commands")
        scene, command = _natural(seed, kind[len(NATURAL) :])
        if command is None:
            raise ValueError(f"scene {seed} has no {kind[len(NATURAL):]!r} command; take seeds from natural_plan")
        return scene, command
    scene = sample_scene(seed, None if objects_world is None else SceneConfig(world=objects_world), split="eval")
    rng = np.random.default_rng(np.random.SeedSequence([seed, SPLITS["eval"], 2]))
    return scene, draw_command(scene, rng, kind)
