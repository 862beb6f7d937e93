"""The evaluation report: lcil's numbers beside the thesis's tables 4.1-4.3, and plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lcil.scene.objects import COLOR_NAMES
from lcil.evaluation.metrics import ATTENTION_THRESHOLD, SLOT_MISREAD_M, THESIS

ROWS = [
    ("Sub-task generation", "subtask_generation"),
    ("Object detection", "detection"),
    ("Attention", "attention"),
    ("Pick", "pick"),
    ("Place (gripper over the bin at release, thesis)", "place"),
    ("Place, strict (cup stands in the bin at the end)", "place_strict"),
    ("Pick + place", "pick_place"),
    ("Task completion (strict place)", "task_completion"),
    ("Task completion (thesis place)", "task_completion_lenient"),
]


def save_figure(fig, path: Path) -> Path:
    """Write a matplotlib figure (making its folder) and free it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _cell(x) -> str:
    return "-" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{x:.3f}"


def _perturbation_line(metrics: dict) -> str:
    kind = metrics.get("perturbation")
    if not kind:
        return ""
    e = metrics.get("perturbation_events", {})
    size = f", mean size {e['mean_size']}" if e.get("mean_size") is not None else ""
    return (f" Perturbation `{kind}` (lcil.sim.perturb): fired {e.get('fired', 0)} times in {e.get('scenes', 0)} scenes"
            f"{size}, skipped {e.get('skipped', 0)} (no free spot, or the command ended first); per scene in "
            "perturbations.json.")


def write_report(metrics: dict, failures: list[dict], out: Path) -> Path:
    groups = ("sorting", "kitting", "overall")
    lines = [
        "# lcil evaluation",
        "",
        f"Controller: `{metrics['controller']}`; {metrics['scenes']} evaluation scenes from seed "
        f"{metrics['first_seed']} ("
        + ("natural commands, the constructions in turn; each in the group its effect belongs to"
           if metrics.get("commands") == "natural" else "half sorting, half kitting")
        + f"); {metrics['seconds']:.0f} s." + _perturbation_line(metrics),
        "",
        "## Model performance summary (thesis table 4.1)",
        "",
        "| | " + " | ".join(f"{g} (lcil)" for g in groups) + " | " + " | ".join(f"{g} (thesis)" for g in groups) + " |",
        "|---|" + "---|" * 6,
    ]
    for label, key in ROWS:
        ours = [_cell(metrics[g].get(key)) for g in groups]
        theirs = [_cell(THESIS[g].get(key.replace("_lenient", ""))) if key not in ("place_strict",) else "-" for g in groups]
        if key == "task_completion":
            theirs = ["-"] * 3  # the thesis judged places leniently; see the next row
        lines.append(f"| {label} | " + " | ".join(ours) + " | " + " | ".join(theirs) + " |")
    counts = metrics["overall"]["counts"]
    lines += [
        "",
        "## Sub-task execution (thesis table 4.2)",
        "",
        "| | sorting | kitting | overall | thesis overall |",
        "|---|---|---|---|---|",
    ]
    for label, ok, att, thesis in (
        ("Pick", "pick_ok", "pick_attempted", "820/856 (0.958)"),
        ("Place (thesis)", "place_ok", "place_attempted", "831/856 (0.971)"),
        ("Place (strict)", "place_strict_ok", "place_attempted", "-"),
        ("Pick + place (thesis)", "pairs_ok", "pairs_attempted", "800/856 (0.935)"),
    ):
        cells = [_count(metrics[g]["counts"], ok, att) for g in groups]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {thesis} |")
    lines += [
        "",
        "## Task completion (thesis table 4.3)",
        "",
        "| | sorting | kitting | overall | thesis overall |",
        "|---|---|---|---|---|",
        "| Pick sub-task completion rate (commands) | "
        + " | ".join(_count(metrics[g]["counts"], "commands_picks_ok", "commands") for g in groups)
        + " | 567/600 (0.945) |",
        "| Place sub-task completion rate (commands, strict) | "
        + " | ".join(_count(metrics[g]["counts"], "commands_places_ok", "commands") for g in groups)
        + " | 576/600 (0.960) |",
        "| Pick completion per required pick (thesis's formula) | "
        + " | ".join(_cell(metrics[g]["pick_completion_rate"]) for g in groups)
        + " | - |",
        "| Place completion per required place (strict) | "
        + " | ".join(_cell(metrics[g]["place_completion_rate"]) for g in groups)
        + " | - |",
        "| Task completion rate (strict) | "
        + " | ".join(_count(metrics[g]["counts"], "completed", "commands") for g in groups)
        + " | 547/600 (0.912, lenient place) |",
        "",
        "A place is attempted only after a successful pick (the machine stops at a failed "
        "sub-task), so lcil's place rates are over attempted places; the thesis scored every pair.",
        "",
        f"Detection: {counts.get('objects_detected', 0)}/{counts.get('objects', 0)} objects on first frames, "
        f"{counts.get('false_positives', 0)} false positives; at pick starts (arm home, cups already placed) "
        f"{counts.get('pick_start_detected', 0)}/{counts.get('pick_start_objects', 0)} objects, "
        f"{counts.get('pick_start_false_positives', 0)} false positives, bins' next free slots read within "
        f"{SLOT_MISREAD_M * 1000:.1f} mm {counts.get('pick_start_bin_slots', 0) - counts.get('pick_start_slot_misreads', 0)}"
        f"/{counts.get('pick_start_bin_slots', 0)} (the runner sent {counts.get('slot_corrections', 0)} bins past a slot "
        "it had filled that the detector read as free). Attention on "
        f"{counts.get('attention_measured', 0)} sub-tasks: pick {_cell(metrics['overall']['attention_pick'])}, "
        f"place {_cell(metrics['overall']['attention_place'])} (threshold {ATTENTION_THRESHOLD}, exact set of fitting objects).",
        "",
    ]
    release = metrics["overall"].get("release_offset_mm", {})
    if release.get("n"):
        lines += [
            f"Release precision over {release['n']} places (the tool centre to the bin's free slot when the cup is let go): "
            f"mean {release['mean']:.1f} mm, median {release['median']:.1f}, p90 {release['p90']:.1f}, p99 {release['p99']:.1f}, max {release['max']:.1f} "
            "(a 5 cm cup has 12.5 mm to its slot's wall or its neighbour).",
            "",
        ]
    falls = metrics["overall"].get("place_falls", {})
    if falls:
        said = {"release": "never stood in the bin after its release", "pick": "knocked over during a later pick",
                "place": "knocked over during a later place", "settle": "fell while the scene settled"}
        lines += [
            "Places not standing at the end, by when the cup stopped standing in its bin: "
            + "; ".join(f"{said.get(k, k)} {n}" for k, n in sorted(falls.items(), key=lambda kv: -kv[1]))
            + " (each failure's moment and the hand's distance are in failures.json).",
            "",
        ]
    if metrics.get("constructions"):
        lines += [
            "## Natural commands by construction",
            "",
            "| construction | commands | sub-task generation | pick | place (strict) | task completion (strict) | (thesis place) |",
            "|---|---|---|---|---|---|---|",
        ]
        for c in metrics["constructions"]:
            m = metrics[c]
            lines.append(
                f"| {c} | {m['counts']['commands']} | {_cell(m['subtask_generation'])} | {_cell(m['pick'])} | "
                f"{_cell(m['place_strict'])} | {_cell(m['task_completion'])} | {_cell(m['task_completion_lenient'])} |"
            )
        lines.append("")
    lines += [
        "## Failures",
        "",
    ]
    if not failures:
        lines.append("None.")
    else:
        lines += ["| first module to fail | commands |", "|---|---|"]
        for module, n in sorted(metrics["failures"].items(), key=lambda kv: -kv[1]):
            lines.append(f"| {module} | {n} |")
        lines += ["", "Examples (all in `failures.json`; videos of the first ones in `videos/`):", ""]
        for f in failures[:10]:
            lines.append(f"- seed {f['seed']} ({f['kind']}) \"{f['command']}\": {f['module']}: {f['reason']}")
    lines += ["", "Plots: `modules.png`, `attention.png`, `attention_confusion.png`.", ""]
    path = Path(out) / "report.md"
    path.write_text("\n".join(lines))
    return path


def _count(counts: dict, ok: str, total: str) -> str:
    n, d = counts.get(ok, 0), counts.get(total, 0)
    return f"{n}/{d} ({_cell(n / d if d else float('nan'))})"


def write_plots(outcomes, metrics: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    keys = ["subtask_generation", "detection", "attention", "pick", "place", "pick_place", "task_completion"]
    labels = ["sub-task\ngeneration", "detection", "attention", "pick", "place", "pick+place", "task\ncompletion"]
    ours = [metrics["overall"][k] for k in keys]
    thesis = [THESIS["overall"][k] for k in keys]
    x = np.arange(len(keys))
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=120, layout="constrained")
    ax.bar(x - 0.2, thesis, 0.4, label="thesis", color="#bbbbbb")
    ax.bar(x + 0.2, ours, 0.4, label="lcil", color="#3b75af")
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylim(min(0.7, np.nanmin(ours + thesis) - 0.05), 1.0)
    ax.set_ylabel("success / accuracy")
    ax.set_title("Per-module performance (overall; lcil's task completion judges places strictly)", fontsize=9)
    ax.legend(fontsize=8)
    save_figure(fig, out / "modules.png")

    # Attention: pick vs place (thesis figure 4-8) and generic vs specific commands (4-9).
    groups = {"pick": [], "place": [], "generic": [], "specific": []}
    for o in outcomes:
        generic = not any(c in o.command.split() for c in COLOR_NAMES)
        for s in o.subtasks:
            if s.attention_correct is None:
                continue
            groups[s.action].append(s.attention_correct)
            groups["generic" if generic else "specific"].append(s.attention_correct)
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120, layout="constrained")
    if any(groups.values()):
        names = list(groups)
        vals = [np.mean(groups[n]) if groups[n] else np.nan for n in names]
        ax.bar(names, vals, color=["#3b75af", "#3b75af", "#e07b39", "#e07b39"])
        for k, n in enumerate(names):
            y = 0.0 if np.isnan(vals[k]) else min(vals[k], 1.0)  # inside the axes
            ax.text(k, y + 0.005, f"n={len(groups[n])}", ha="center", fontsize=7)
        ax.set_ylim(0.0, 1.05)
        ax.set_ylabel(f"attention accuracy (threshold {ATTENTION_THRESHOLD})")
    else:
        _no_attention(ax)
    ax.set_title("Attention by sub-task and by command specificity", fontsize=9)
    save_figure(fig, out / "attention.png")

    # Slot-level attention confusion (target / other slot vs marked / not marked), per sub-task kind.
    fig, axes = plt.subplots(1, 2, figsize=(6.4, 3.0), dpi=120, layout="constrained")
    for ax, action in zip(axes, ("pick", "place")):
        mats = [s.attention_confusion for o in outcomes for s in o.subtasks if s.action == action and s.attention_confusion]
        ax.set_title(f"{action} (n={len(mats)} sub-tasks)", fontsize=9)
        if not mats:
            _no_attention(ax)
            continue
        m = np.sum(np.asarray(mats), axis=0)
        rates = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
        ax.imshow(rates, cmap="Blues", vmin=0, vmax=1)
        for i in range(2):
            for j in range(2):
                ax.text(j, i, f"{m[i, j]}\n({rates[i, j]:.3f})", ha="center", va="center", fontsize=8,
                        color="white" if rates[i, j] > 0.5 else "black")
        ax.set_xticks([0, 1], ["attended", "not attended"], fontsize=8)
        ax.set_yticks([0, 1], ["target", "other"], fontsize=8)
    fig.suptitle(f"Attention confusion over the detected objects' slots (threshold {ATTENTION_THRESHOLD})", fontsize=9)
    save_figure(fig, out / "attention_confusion.png")


def _no_attention(ax) -> None:
    ax.text(0.5, 0.5, "no attention scores\n(the expert oracle has none)", ha="center", va="center", transform=ax.transAxes, fontsize=8)
    ax.set_axis_off()
