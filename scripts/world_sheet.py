"""Render the README's sheet of varied worlds: one row per axis, the same scenes in each.

    .venv/bin/python scripts/world_sheet.py docs/worlds.jpg --seeds 0,3,6
"""

from __future__ import annotations

import argparse

import numpy as np
from PIL import Image, ImageDraw

from lcil.scene.sampler import SceneConfig, sample_scene
from lcil.scene.world import AXES, WorldConfig
from lcil.sim.table_top import CameraConfig, TableTop


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out")
    p.add_argument("--seeds", default="0,3,6", help="evaluation scene seeds, comma-separated")
    args = p.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    rows = []
    for axis in ("thesis", *AXES, "looks", "all"):
        world = WorldConfig() if axis == "thesis" else WorldConfig.preset("varied", axis)
        tiles = []
        for seed in seeds:
            sim = TableTop(sample_scene(seed, SceneConfig(world=world), "eval"), CameraConfig(240, 320))
            tiles.append(sim.render())
            sim.close()
        row = Image.fromarray(np.concatenate(tiles, axis=1))
        ImageDraw.Draw(row).text((6, 4), axis if axis == "thesis" else f"varied: {axis}", fill=(255, 255, 255), stroke_width=2, stroke_fill=(0, 0, 0))
        rows.append(np.asarray(row))
    Image.fromarray(np.concatenate(rows, axis=0)).save(args.out, quality=85)


if __name__ == "__main__":
    main()
