"""``meta/world.json``: how each episode's scene looked (:mod:`lcil.scene.world`).

LeRobot's episode metadata has no slot for it; this file, keyed by episode index,
holds each episode's world (preset, axes, the drawn lighting, table, camera jitter,
distractors and shades, and which values were held out), or null for an episode of
the thesis world. A dataset recorded only in the thesis world has no such file.
The card documents it; :func:`episode_worlds` reads it for filtering.
"""

from __future__ import annotations

import json
from pathlib import Path

WORLD_FILE = "meta/world.json"


def write_worlds(root: Path, worlds: list[dict | None]) -> Path | None:
    """Write one entry per episode, in episode order; nothing where every one is the thesis world's."""
    path = Path(root) / WORLD_FILE
    if all(w is None for w in worlds):
        if path.exists():
            path.unlink()
        return None
    doc = {
        "about": "each episode's world: lcil.scene.world.WorldSpec as a dict; null: the thesis world",
        "episodes": {str(e): w for e, w in enumerate(worlds)},
    }
    path.write_text(json.dumps(doc, indent=1))
    return path


def episode_worlds(root: Path, episodes: int | None = None) -> list[dict | None]:
    """Each episode's world dict (None: the thesis world), ``episodes`` entries long
    (default: the dataset's episode count)."""
    root = Path(root)
    if episodes is None:
        episodes = int(json.loads((root / "meta" / "info.json").read_text())["total_episodes"])
    path = root / WORLD_FILE
    saved = json.loads(path.read_text())["episodes"] if path.exists() else {}
    return [saved.get(str(e)) for e in range(episodes)]
