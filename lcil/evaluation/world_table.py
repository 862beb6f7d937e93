"""The world benchmark: the thesis world and each axis of the varied one x runner
(``lcil bench worlds``), one table and one plot.

A sweep is a folder of ordinary ``lcil eval`` runs, ``<root>/<world>/<runner>/``, so
each cell can be opened or re-run on its own; the same evaluation scenes (layouts and
commands) in the look axes' rows, so they differ by the look alone; the object axes'
rows lay out their own objects (shapes and sizes; 7-10 objects a scene).
"""

from __future__ import annotations

import json
from pathlib import Path

from lcil.scene.world import LOOK_AXES, OBJECT_AXES, WorldConfig

# Every axis on its own, the look axes together (on the thesis's objects), then every
# axis at once. The object rows read through a
# detector of their own (``lcil bench worlds --object-detector``, the hue detector by
# default: it reads the shapes under the thesis's look); the all row, the looks and the
# objects together, through ``--detector``, a learned one trained with the shapes. The
# shapes and all rows want a policy trained on the shapes (README, "More than cups").
ROWS: tuple[str, ...] = ("thesis", *LOOK_AXES, "looks", *OBJECT_AXES, "all")
RUNNERS: dict[str, str] = {"lcil": "lcil policy", "expert": "expert oracle"}


def object_row(row: str) -> bool:
    """Whether ``row`` changes what is on the table (shapes, crowd) rather than how it looks."""
    return row in OBJECT_AXES


def world_of(row: str) -> WorldConfig | None:
    if row not in ROWS:
        raise ValueError(f"unknown world row {row!r}; choose from {', '.join(ROWS)}")
    return None if row == "thesis" else WorldConfig.preset("varied", row)


def cell_dir(root: Path, row: str, runner: str) -> Path:
    return Path(root) / row / runner


def _metrics(root: Path, row: str, runner: str) -> dict | None:
    path = cell_dir(root, row, runner) / "metrics.json"
    return json.loads(path.read_text()) if path.exists() else None


def table(root: Path, runners: tuple[str, ...]) -> str:
    """Strict task completion (and detection, pick, strict place) per world row and runner."""
    lines = [
        "| world | " + " | ".join(f"{RUNNERS[r]}: task completion (strict) / detection / pick / strict place" for r in runners) + " |",
        "|---|" + "---|" * len(runners),
    ]
    for row in ROWS:
        cells = []
        for r in runners:
            m = _metrics(root, row, r)
            if m is None:
                cells.append("-")
                continue
            o = m["overall"]
            if o.get("detection") is None:
                cells.append(f"**{_figure(o['task_completion'])}**")
            else:
                cells.append(f"**{_figure(o['task_completion'])}** / " + " / ".join(_figure(o.get(k)) for k in ("detection", "pick", "place_strict")))
        if any(c != "-" for c in cells):
            lines.append(f"| {row if row == 'thesis' else 'varied, axis ' + row} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plotted_rows(root: Path, runners: tuple[str, ...]) -> list[str]:
    """The rows with at least one finished cell, in table order."""
    return [row for row in ROWS if any(_metrics(root, row, r) is not None for r in runners)]


def _figure(value) -> str:
    """A rate to three places; "-" where there was nothing to count (no picks made)."""
    return "-" if value is None or value != value else f"{value:.3f}"


def plot(root: Path, runners: tuple[str, ...], path: Path) -> Path:
    """Strict task completion per world row, one bar per runner."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from lcil.evaluation.report import save_figure

    rows = plotted_rows(root, runners)  # a row not run is no bar at 0
    fig, ax = plt.subplots(figsize=(7.0, 3.2), dpi=120)
    width = 0.8 / max(len(runners), 1)
    for k, r in enumerate(runners):
        values = [(_metrics(root, row, r) or {}).get("overall", {}).get("task_completion") for row in rows]
        xs = np.arange(len(rows)) + (k - (len(runners) - 1) / 2) * width
        ax.bar(xs, [v if v is not None else 0.0 for v in values], width, label=RUNNERS[r])
    ax.axhline(0.95, color="grey", lw=0.8, ls="--")
    ax.set_xticks(range(len(rows)), rows)
    ax.set_ylim(0, 1.02)
    ax.set_ylabel("task completion (strict)")
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    return save_figure(fig, path)
