"""The perturbation benchmark: every perturbation x runner, one table (``lcil bench perturb``).

A sweep is a folder of ordinary ``lcil eval`` runs, ``<root>/<perturbation>/<runner>/``
(``none`` is the unperturbed world), so each cell can be opened, re-run or compared on
its own; :func:`table` reads their ``metrics.json`` and writes one markdown table:
strict task completion, the first-attempt figure and retries where recovery is on, and
the first failing module of the most failed commands.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from lcil.sim.perturb import PERTURBATIONS

ROWS = ("none",) + PERTURBATIONS


@dataclass(frozen=True)
class Runner:
    name: str  # the sweep folder's name
    label: str  # the table's column
    expert: bool
    recovery: bool


RUNNERS = (
    Runner("lcil", "lcil, no recovery", expert=False, recovery=False),
    Runner("lcil-recovery", "lcil, recovery", expert=False, recovery=True),
    Runner("expert", "expert oracle, no recovery", expert=True, recovery=False),
    Runner("expert-recovery", "expert oracle, recovery", expert=True, recovery=True),
)
RUNNER_NAMES = tuple(r.name for r in RUNNERS)


def runner(name: str) -> Runner:
    for r in RUNNERS:
        if r.name == name:
            return r
    raise ValueError(f"unknown runner {name!r}; choose from {', '.join(RUNNER_NAMES)}")


def cell_dir(root: Path, perturbation: str, name: str) -> Path:
    return Path(root) / perturbation / name


def done(root: Path, perturbation: str, name: str, scenes: int, first_seed: int, controller: str,
         on_move: str | None = None) -> bool:
    """A finished run of this cell with the same scenes, controller and (recovery on) the
    same ``on_move`` (a sweep resumes)."""
    path = cell_dir(root, perturbation, name) / "metrics.json"
    if not path.exists():
        return False
    m = json.loads(path.read_text())
    same = m.get("scenes") == scenes and m.get("first_seed") == first_seed and same_controller(m.get("controller"), controller)
    return same and (on_move is None or m.get("on_move") == on_move)


def same_controller(a: str | None, b: str) -> bool:
    """The expert, or the same checkpoint however its path was spelled."""
    if a is None or "expert" in (a, b):
        return a == b
    return Path(a).resolve() == Path(b).resolve()


def _top_failure(failures: dict[str, int]) -> str:
    if not failures:
        return "-"
    module, n = max(failures.items(), key=lambda kv: (kv[1], kv[0]))
    return f"{module} ({n})"


def _cell(m: dict, recovery: bool) -> str:
    o = m["overall"]
    text = f"**{o['task_completion']:.3f}**"
    if recovery:
        text += f" (first try {o['task_completion_first_attempt']:.3f}, {o['retries']} retries)"
    return text + f"; {_top_failure(m.get('failures', {}))}"


def _fired(m: dict) -> str:
    e = m.get("perturbation_events")
    if not e:
        return "-"
    return f"{e.get('fired', 0)} / {e.get('skipped', 0)}"


def table(root: Path, runners: tuple[str, ...] = RUNNER_NAMES) -> str:
    """The markdown table of every finished cell under ``root`` (missing cells: '-')."""
    root = Path(root)
    cols = [runner(n) for n in runners]
    lines = [
        "| perturbation | fired / skipped | " + " | ".join(c.label for c in cols) + " |",
        "|---|---|" + "---|" * len(cols),
    ]
    for p in ROWS:
        cells, fired = [], "-"
        for c in cols:
            path = cell_dir(root, p, c.name) / "metrics.json"
            if not path.exists():
                cells.append("-")
                continue
            m = json.loads(path.read_text())
            cells.append(_cell(m, c.recovery))
            if fired == "-":
                fired = _fired(m)
        if any(x != "-" for x in cells):
            lines.append(f"| {p} | {fired} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
