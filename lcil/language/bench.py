"""Measurements of the language pipeline: tag accuracy and parse latency.

``lcil bench language`` prints them; the tests assert the goals on smaller sets.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

from lcil.language import generator as G
from lcil.language import vocabulary as V
from lcil.language.setup_data import TRAIN_COLORS, TRAIN_SEED, tagged_commands
from lcil.language.tagger import tag


def evaluation_sets(n: int = 2000) -> dict[str, list[G.Tagged]]:
    """Generated commands the tagger never trained on (other seeds), and commands whose
    colours and nouns never appear in training at all."""
    return {
        "generated (training words)": tagged_commands(n, TRAIN_SEED + 1, G.DEFAULT_LEXICON, TRAIN_COLORS),
        "held out (unseen colours and nouns)": tagged_commands(n, TRAIN_SEED + 2, G.HELD_OUT_LEXICON, V.HELD_OUT_COLORS),
    }


@dataclass
class TagScore:
    correct: int
    total: int
    errors: Counter

    @property
    def accuracy(self) -> float:
        return self.correct / self.total if self.total else float("nan")


def tag_accuracy(sentences: list[G.Tagged], model: str, rules: bool) -> TagScore:
    correct = total = 0
    errors: Counter = Counter()
    for sentence in sentences:
        words = [w for w, _ in sentence]
        for (w, gold), (_, got) in zip(sentence, tag(words, model, rules), strict=True):
            total += 1
            if gold == got:
                correct += 1
            else:
                errors[(w, gold, got)] += 1
    return TagScore(correct, total, errors)


def tag_accuracy_table(n: int = 2000) -> str:
    rows = [
        "| test set | NLTK English model | + rules | fine-tuned | fine-tuned + rules (used) |",
        "|---|---|---|---|---|",
    ]
    for name, sentences in evaluation_sets(n).items():
        cells = [f"{tag_accuracy(sentences, m, r).accuracy:.4f}" for m, r in (("eng", False), ("eng", True), ("lcil", False), ("lcil", True))]
        rows.append(f"| {name}, {n} commands | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def parse_latency(n: int = 2000, seed: int = 0, repeats: int = 3) -> dict[str, float]:
    """Milliseconds per ``parse`` call on generated commands in sampled scenes (after load)."""
    from lcil.language.parser import parse, spec_objects
    from lcil.scene.commands import draw_command
    from lcil.scene.sampler import sample_scene

    rng = np.random.default_rng(seed)
    cases = []
    for k in range(n):
        scene = sample_scene(10_000 + k % 200)
        command = draw_command(scene, rng, ("sorting", "kitting")[k % 2])
        cases.append((G.surface(G.command_wording(command, rng)), spec_objects(scene)))
    parse(*cases[0])  # load the tagger and the chunker
    times = np.empty((repeats, len(cases)))
    for r in range(repeats):
        for k, (text, objects) in enumerate(cases):
            t0 = time.perf_counter()
            parse(text, objects)
            times[r, k] = (time.perf_counter() - t0) * 1e3
    # Each command's best of ``repeats``: one-off stalls of the (shared, virtual)
    # machine say nothing about the parser; the worst single call is reported too.
    best = times.min(axis=0)
    return {
        "mean_ms": float(best.mean()),
        "p50_ms": float(np.median(best)),
        "p99_ms": float(np.percentile(best, 99)),
        "max_ms": float(best.max()),
        "worst_single_call_ms": float(times.max()),
    }


def latency_table(n: int = 2000) -> str:
    """Parse latency over ``n`` generated commands, as a markdown table."""
    lat = parse_latency(n)
    return "\n".join(
        [
            "| parse latency after load (best of 3 per command) | mean | median | p99 | max | worst single call |",
            "|---|---|---|---|---|---|",
            f"| {n} generated commands | {lat['mean_ms']:.2f} ms | {lat['p50_ms']:.2f} ms | "
            f"{lat['p99_ms']:.2f} ms | {lat['max_ms']:.2f} ms | {lat['worst_single_call_ms']:.1f} ms |",
        ]
    )


# -- command sets: natural phrasings with their expected expansions ----------------------


@dataclass
class CommandCase:
    scene: str
    text: str
    expected: list[tuple[str, int]] | None  # None: the parser must refuse it
    error: str | None = None  # text the refusal must contain


@dataclass
class SetScore:
    cases: int
    correct: int
    wrong: list[tuple[CommandCase, str]]

    @property
    def accuracy(self) -> float:
        return self.correct / self.cases if self.cases else float("nan")


def read_command_set(path) -> tuple[dict[str, list], list[CommandCase]]:
    """Scenes and cases of a hand-written set (format in its header)."""
    from pathlib import Path

    from lcil.language.parser import SceneObject

    scenes: dict[str, list] = {}
    cases: list[CommandCase] = []
    for n, raw in enumerate(Path(path).read_text().splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith("scene "):
            name, objects = line[len("scene ") :].split(":", 1)
            scene = []
            for item in objects.split(";"):
                kind, color, x, y = item.split()
                scene.append(SceneObject(kind, color, (float(x), float(y))))
            scenes[name.strip()] = scene
            continue
        try:
            name, text, expansion = (part.strip() for part in line.split("|"))
        except ValueError:
            raise ValueError(f"{path}:{n}: expected 'SCENE | command | expansion', got {raw!r}") from None
        if name not in scenes:
            raise ValueError(f"{path}:{n}: scene {name!r} is not defined above its commands")
        if expansion.startswith("error"):
            cases.append(CommandCase(name, text, None, expansion.partition(":")[2].strip() or None))
        else:
            steps = [("pick" if tok[0] == "p" else "place", int(tok[1:])) for tok in expansion.split()]
            cases.append(CommandCase(name, text, steps))
    return scenes, cases


def score_command_set(path) -> SetScore:
    """How many of a set's commands parse to their expansion (or are refused as expected).

    A step also counts as wrong if its words do not fit its target (a pick of the red
    cup that names another colour): the policy only reads the words.
    """
    from lcil.language.parser import ParseError, parse

    scenes, cases = read_command_set(path)
    wrong = []
    for case in cases:
        scene = scenes[case.scene]
        try:
            steps = parse(case.text, scene)
        except ParseError as exc:
            if case.expected is None and (case.error is None or case.error in str(exc)):
                continue
            wrong.append((case, f"error: {exc}"))
            continue
        got = [(s.action, s.target) for s in steps]
        fits = all(s.color is None or scene[s.target].color == s.color for s in steps)
        if case.expected is None or got != case.expected or not fits:
            wrong.append((case, " ".join(("p" if a == "pick" else "P") + str(t) for a, t in got)))
    return SetScore(len(cases), len(cases) - len(wrong), wrong)


def natural_set(scenes: int = 300, first_seed: int = 0):
    """(scene, command) for every construction that fits each of ``scenes`` training scenes."""
    from lcil.language import natural
    from lcil.scene.sampler import sample_scene

    cases = []
    for seed in range(first_seed, first_seed + scenes):
        scene = sample_scene(seed)
        for k, construction in enumerate(natural.CONSTRUCTIONS):
            command = natural.draw(scene, np.random.default_rng([seed, k, 17]), construction)
            if command is not None:
                cases.append((scene, command))
    return cases


def natural_set_score(scenes: int = 300) -> tuple[Counter, Counter, list]:
    """Per construction: commands, commands parsed to their meaning, and the misses."""
    from lcil.language.parser import ParseError, parse, spec_objects

    total, correct, misses = Counter(), Counter(), []
    for scene, command in natural_set(scenes):
        total[command.construction] += 1
        want = [(s.action, s.phrase.color, s.target) for s in command.subtasks(scene)]
        try:
            got = [(s.action, s.color, s.target) for s in parse(command.text, spec_objects(scene))]
        except ParseError as exc:
            got = f"error: {exc}"
        if got == want:
            correct[command.construction] += 1
        else:
            misses.append((command, want, got))
    return total, correct, misses


def command_sets_table(scenes: int = 300, handwritten=None) -> str:
    """Both command sets' scores as markdown: the generator's phrasings and the hand-written set."""
    total, correct, _ = natural_set_score(scenes)
    rows = ["| command set | commands | parsed to their expansion |", "|---|---|---|"]
    for c in sorted(total):
        rows.append(f"| generated: {c} | {total[c]} | {correct[c] / total[c]:.4f} |")
    n, k = sum(total.values()), sum(correct.values())
    rows.append(f"| generated, all constructions ({scenes} scenes) | {n} | {k / n:.4f} |")
    if handwritten is not None:
        score = score_command_set(handwritten)
        rows.append(f"| written by hand (`{handwritten}`) | {score.cases} | {score.accuracy:.4f} |")
        for case, got in score.wrong:
            rows.append(f"| miss: \"{case.text}\" | | got {got} |")
    return "\n".join(rows)
