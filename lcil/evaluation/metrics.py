"""Metric arithmetic (thesis 4.1.3, tables 4.1-4.3) over command outcomes.

Pure: it reads :class:`lcil.evaluation.scoring.CommandOutcome`-shaped records, so
tests can feed hand-made outcomes.
"""

from __future__ import annotations

import json
import math
from collections import Counter

import numpy as np

from lcil.scene.objects import BIN_SLOT_OFFSET

# Thesis 4.1.3: an object counts as attended when its sigmoid score reaches 0.95.
# (The policy's own selection threshold, 0.5, decides which slots it may act on:
# a different question.)
ATTENTION_THRESHOLD = 0.95
# A bin's next free slot read further than half the small bin's slot pitch from the true
# one sends the place that follows to another slot (onto a cup, or past the wall).
SLOT_MISREAD_M = BIN_SLOT_OFFSET

KINDS = ("sorting", "kitting")
METRIC_KEYS = (
    "subtask_generation",
    "detection",
    "attention",
    "pick",
    "place",
    "place_strict",
    "pick_place",
    "task_completion",
)

# Thesis table 4.1 (and 4.2/4.3 counts), the numbers to beat.
THESIS = {
    "sorting": {"subtask_generation": 1.000, "detection": 0.996, "attention": 0.761, "pick": 0.963, "place": 0.972, "pick_place": 0.935, "task_completion": 0.910},
    "kitting": {"subtask_generation": 1.000, "detection": 0.998, "attention": 0.859, "pick": 0.953, "place": 0.970, "pick_place": 0.934, "task_completion": 0.913},
    "overall": {"subtask_generation": 1.000, "detection": 0.997, "attention": 0.811, "pick": 0.958, "place": 0.971, "pick_place": 0.935, "task_completion": 0.912},
}


def _ratio(n: int, d: int) -> float:
    return n / d if d else float("nan")


def _spread(values: list[float]) -> dict:
    if not values:
        return {"n": 0}
    v = np.asarray(values, dtype=float)
    return {"n": len(v), "mean": float(v.mean()), "median": float(np.median(v)), "p90": float(np.percentile(v, 90)), "p99": float(np.percentile(v, 99)), "max": float(v.max())}


def summarize(outcomes) -> dict:
    """{sorting, kitting, overall} -> metric fractions and the counts behind them.

    Natural commands add one group per construction (``"by_colour"``, ...), listed
    under ``"constructions"``; every command is also in sorting or kitting (by
    property or by count) and in overall.
    """
    groups = {k: [o for o in outcomes if o.kind == k] for k in KINDS}
    groups["overall"] = list(outcomes)
    constructions = sorted({c for o in outcomes if (c := getattr(o, "construction", None))})
    for c in constructions:
        groups[c] = [o for o in outcomes if getattr(o, "construction", None) == c]
    out = {name: _group(items) for name, items in groups.items()}
    if constructions:
        out["constructions"] = constructions
    return out


def _group(outcomes) -> dict:
    c = Counter()
    retry_reasons = Counter()
    falls = Counter()  # strict-place failures by when the cup stopped standing (scoring.FALLS)
    offsets: list[float] = []  # mm, each final place's release from its slot
    for o in outcomes:
        c["commands"] += 1
        c["generation_ok"] += bool(o.subtask_generation)
        c["objects"] += o.detection.objects
        c["objects_detected"] += o.detection.detected
        c["false_positives"] += o.detection.false_positives
        later = o.detection_pick_starts
        c["pick_start_objects"] += later.objects
        c["pick_start_detected"] += later.detected
        c["pick_start_false_positives"] += later.false_positives
        slot_errors = [e for look in getattr(o, "pick_start_slot_errors", []) for e in look]
        c["pick_start_bin_slots"] += len(slot_errors)
        c["pick_start_slot_misreads"] += sum(e > SLOT_MISREAD_M for e in slot_errors)
        c["slot_corrections"] += getattr(o, "slot_corrections", 0)
        c["required_subtasks"] += o.expected_subtasks
        c["completed"] += bool(o.completed)
        c["completed_lenient"] += bool(o.completed_lenient)
        c["completed_first_attempt"] += bool(o.completed_first_attempt)
        attempts = list(getattr(o, "attempts", None) or o.subtasks)
        firsts = [a for a in attempts if a.attempt == 0 and a.retry_reason is None]
        for a in firsts:
            c[f"{a.action}_first_attempted"] += 1
            c[f"{a.action}_first_ok"] += bool(a.success)
        for a in attempts:
            if a.retry_reason is not None:
                c["retries"] += 1
                retry_reasons[a.retry_reason.split(":")[0]] += 1
        subs = list(o.subtasks)
        for s in subs:
            if s.attention_correct is not None:
                c["attention_measured"] += 1
                c["attention_ok"] += bool(s.attention_correct)
                c[f"attention_measured_{s.action}"] += 1
                c[f"attention_ok_{s.action}"] += bool(s.attention_correct)
            c[f"{s.action}_attempted"] += 1
            c[f"{s.action}_ok"] += bool(s.success)
            if s.action == "place":
                c["place_strict_ok"] += bool(s.success_strict)
                if getattr(s, "fell", None) is not None:
                    falls[s.fell] += 1
                if s.release_offset_mm is not None:
                    offsets.append(float(s.release_offset_mm))
        picks = [s for s in subs if s.action == "pick"]
        places = [s for s in subs if s.action == "place"]
        for k, pick in enumerate(picks):
            c["pairs_attempted"] += 1
            place = places[k] if k < len(places) else None
            c["pairs_ok"] += bool(pick.success and place is not None and place.success)
            c["pairs_strict_ok"] += bool(pick.success and place is not None and place.success_strict)
        need = o.expected_subtasks // 2  # a pick and a place per cup
        c["required_picks"] += need
        # Thesis table 4.3 prints its rates as commands (x/300): every required pick
        # (or place) of the command succeeded.
        c["commands_picks_ok"] += bool(need and sum(bool(p.success) for p in picks) == need)
        c["commands_places_ok"] += bool(need and sum(bool(q.success_strict) for q in places) == need)
    metrics = {
        "subtask_generation": _ratio(c["generation_ok"], c["commands"]),
        "detection": _ratio(c["objects_detected"], c["objects"]),
        "detection_pick_start": _ratio(c["pick_start_detected"], c["pick_start_objects"]),
        # Each found bin's next free slot at pick starts after the first (cups already put
        # away), within SLOT_MISREAD_M of the true one.
        "slot_reading_pick_start": _ratio(c["pick_start_bin_slots"] - c["pick_start_slot_misreads"], c["pick_start_bin_slots"]),
        "attention": _ratio(c["attention_ok"], c["attention_measured"]),
        "pick": _ratio(c["pick_ok"], c["pick_attempted"]),
        "place": _ratio(c["place_ok"], c["place_attempted"]),
        "place_strict": _ratio(c["place_strict_ok"], c["place_attempted"]),
        "pick_place": _ratio(c["pairs_ok"], c["pairs_attempted"]),
        "pick_place_strict": _ratio(c["pairs_strict_ok"], c["pairs_attempted"]),
        "task_completion": _ratio(c["completed"], c["commands"]),
        "task_completion_lenient": _ratio(c["completed_lenient"], c["commands"]),
        # Thesis table 4.3: correct sub-tasks over the sub-tasks the commands require.
        "pick_completion_rate": _ratio(c["pick_ok"], c["required_picks"]),
        "place_completion_rate": _ratio(c["place_strict_ok"], c["required_picks"]),
        "attention_pick": _ratio(c["attention_ok_pick"], c["attention_measured_pick"]),
        "attention_place": _ratio(c["attention_ok_place"], c["attention_measured_place"]),
        # Recovery (lcil eval --recovery on): the same figures on first attempts only, and the
        # retries used with their kinds (retry, slip, place, grow).
        "task_completion_first_attempt": _ratio(c["completed_first_attempt"], c["commands"]),
        "pick_first_attempt": _ratio(c["pick_first_ok"], c["pick_first_attempted"]),
        "place_first_attempt": _ratio(c["place_first_ok"], c["place_first_attempted"]),
        "retries": c["retries"],
        "retry_reasons": dict(retry_reasons),
        # How precisely the cups were let go: the tool centre to the slot at release (mm).
        "release_offset_mm": _spread(offsets),
        # Where the strict places were lost: the cup never stood in its bin after its
        # release, or stood and was knocked over by a later pick or place, or settling.
        "place_falls": dict(falls),
    }
    metrics["counts"] = dict(c)
    return metrics


def blame(outcome) -> str:
    """The first module that went wrong in a failed command.

    Modules feed each other (thesis 4.2.2: a detection error cascades), so the
    earliest one counts: detection, then the parser's sub-tasks, then attention,
    then the control model's pick or place.
    """
    if outcome.completed:
        return "none"
    if outcome.failure and outcome.failure.startswith("error:"):
        return "error (the runner raised)"
    if outcome.detection.detected < outcome.detection.objects or outcome.detection.false_positives:
        return "detection (first frame)"
    if not outcome.subtask_generation:
        return "parser (sub-task generation)"
    failed = next((k for k, s in enumerate(outcome.subtasks) if not s.succeeded), None)
    # A detection slip at a pick start is the cause only if it came before the first failed
    # sub-task (a cup knocked over by a bad place is then missed, as a consequence). The
    # first pick starts on the first frame, judged above; the list holds the picks after it.
    picks = sum(s.action == "pick" for s in outcome.subtasks[: (len(outcome.subtasks) if failed is None else failed + 1)])
    if not all(outcome.pick_starts_clean[: max(picks - 1, 0)]):
        return "detection (pick start)"
    slots = getattr(outcome, "pick_start_slot_errors", [])[: max(picks - 1, 0)]
    if any(e > SLOT_MISREAD_M for look in slots for e in look):
        return "detection (a bin's free slot at a pick start)"
    failed = None if failed is None else outcome.subtasks[failed]
    if failed is not None and failed.attention_correct is False:
        return "attention"
    return failure_module(outcome.failure)


def failure_module(failure: str | None) -> str:
    """Which module a failure belongs to, from the runner's reason text."""
    if failure is None:
        return "none"
    head = failure.split(":", 1)[0]
    if head == "parser":
        return "parser (sub-task generation)"
    text = failure.lower()
    if "timed out" in text:
        return "control: timed out"
    if text.startswith("control: pick"):
        return "control: pick"
    if "not standing in the bin" in text:
        return "control: place (cup not in the bin at the end)"
    if text.startswith("control: place"):
        return "control: place"
    if "sub-tasks the command requires were carried out" in text:
        return "control: command left short (sub-tasks missing)"
    if text.startswith("control: add:") and "not in a bin" in text:
        return "control: added cup (not in a bin)"
    if text.startswith("control: add:") and "was moved" in text:
        return "control: added cup (moved, not covered)"
    return head


def taxonomy(outcomes) -> dict[str, int]:
    return dict(Counter(blame(o) for o in outcomes if not o.completed))


def headline(metrics: dict) -> str:
    """One line of the overall figures, as ``lcil eval`` prints it."""
    o = metrics["overall"]
    return (
        f"task completion {o['task_completion']:.3f} (strict place; thesis-style {o['task_completion_lenient']:.3f}), "
        f"pick {o['pick']:.3f}, place {o['place']:.3f} / strict {o['place_strict']:.3f}, attention {o['attention']:.3f}, "
        f"detection {o['detection']:.4f}, sub-task generation {o['subtask_generation']:.3f}"
    )


def strict_json(value, **kwargs) -> str:
    """JSON that every parser reads (Node, jq, browsers): a figure that does not apply
    (a NaN ratio, such as the oracle's attention) is written as null."""

    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(value), allow_nan=False, **kwargs)
