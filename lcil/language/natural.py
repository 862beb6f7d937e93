"""Commands as people type them, each with the sub-tasks it means (beyond the thesis).

:func:`draw` writes a command of one construction for a scene: a polite frame, colours
coordinated before one noun, several destinations, sorting by colour, exclusion,
indefinite articles, "both", numerals, other prepositions or plural definites. The
meaning is drawn first (which cups go to which bin) and the words written from it,
so :meth:`NaturalCommand.subtasks` is the expansion the parser must find, computed
here from the scene's ground truth without the parser.

The evaluation (``lcil eval --commands natural``) scores these end to end; the tests
parse thousands of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lcil.language import generator as G
from lcil.scene.commands import HOME_XY, NUMBER_WORDS, ObjectPhrase, SubTask, draw_command, expand
from lcil.scene.objects import SceneSpec

CONSTRUCTIONS = (
    "polite",
    "coordinated",
    "destinations",
    "by_colour",
    "exclusion",
    "indefinite",
    "both",
    "numerals",
    "prepositions",
    "plural_definite",
)
MATCH = "matching"  # a part whose cups each go to the bin of their own colour


@dataclass(frozen=True)
class Selection:
    """Cups a phrase names: a colour (None = any), how many (None = all), colours left out."""

    color: str | None = None
    count: int | None = None
    exclude: tuple[str, ...] = ()


@dataclass(frozen=True)
class Part:
    """Cups and where they go: a bin colour (None: the only bin) or :data:`MATCH`."""

    cups: tuple[Selection, ...]
    bin: str | None


@dataclass(frozen=True)
class NaturalCommand:
    text: str
    construction: str
    kind: str  # "sorting" (by property) or "kitting" (by count): the group its effect belongs to
    parts: tuple[Part, ...] = ()
    thesis: object | None = None  # a polite command wraps one of the thesis's commands

    def subtasks(self, scene: SceneSpec) -> list[SubTask]:
        """What the command means in ``scene``: its pick and place steps, in order."""
        if self.thesis is not None:
            return expand(self.thesis, scene)
        return expand_parts(self.parts, scene)


def _home_distance(scene: SceneSpec, i: int) -> float:
    o = scene.objects[i]
    return math.hypot(o.x - HOME_XY[0], o.y - HOME_XY[1])


def expand_parts(parts: tuple[Part, ...], scene: SceneSpec) -> list[SubTask]:
    """Pick and place steps; picks go to the matching cup nearest the gripper's home."""
    remaining = sorted(scene.loose_graspables, key=lambda i: (_home_distance(scene, i), i))
    bins = {scene.objects[i].color: i for i in scene.bins}
    out: list[SubTask] = []

    def fits(i: int, sel: Selection) -> bool:
        color = scene.objects[i].color
        return (sel.color is None or color == sel.color) and color not in sel.exclude

    def pick(i: int, named: str | None) -> SubTask:
        still = tuple(sorted(k for k in remaining if named is None or scene.objects[k].color == named))
        remaining.remove(i)
        return SubTask("pick", ObjectPhrase("cup", named), i, still)

    for part in parts:
        for sel in part.cups:
            chosen = [i for i in remaining if fits(i, sel)]
            if part.bin == MATCH:
                chosen = [i for i in chosen if scene.objects[i].color in bins]
            chosen = chosen if sel.count is None else chosen[: sel.count]
            for i in chosen:
                named = scene.objects[i].color if (sel.exclude or part.bin == MATCH) else sel.color
                target = bins[scene.objects[i].color] if part.bin == MATCH else _bin(scene, part.bin)
                out.append(pick(i, named))
                color = scene.objects[target].color if part.bin == MATCH else part.bin
                out.append(SubTask("place", ObjectPhrase("bin", color), target, (target,)))
    return out


def _bin(scene: SceneSpec, color: str | None) -> int:
    found = [i for i in scene.bins if color is None or scene.objects[i].color == color]
    if len(found) != 1:
        raise ValueError(f"no single {color} bin in the scene")
    return found[0]


# -- words -----------------------------------------------------------------------------------

_PUT = ("put", "place", "move", "drop", "transfer", "bring", "set")
_PREFIXES = ("please", "can you", "could you", "could you please", "would you", "would you kindly", "kindly", "hey robot,", "ok robot,", "robot, please", "now", "will you")
_SUFFIXES = (" please", ", please", ", thanks", ", thank you", " thanks", " now", " please, thanks")


def _choice(rng: np.random.Generator, options):
    return options[int(rng.integers(len(options)))]


def _distinct(rng: np.random.Generator, options, k: int) -> list[str]:
    """k different colours of ``options``, in random order."""
    return [str(c) for c in rng.permutation(list(options))[:k]]


def _bin_np(color: str | None, rng, preps=("in", "into", "inside")) -> str:
    noun = _choice(rng, ("bin", "bin", "box", "basket", "container"))
    return f"{_choice(rng, preps)} the {color + ' ' if color else ''}{noun}"


def _cup_noun(rng, plural: bool) -> str:
    noun = _choice(rng, ("cup", "cup", "mug"))
    return noun + "s" if plural else noun


def _number(n: int, rng) -> str:
    return str(n) if rng.random() < 0.4 else NUMBER_WORDS[n]


def _all_np(color: str | None, rng) -> str:
    """All the cups of a colour, in one of the ways people say it."""
    c = f"{color} " if color else ""
    form = int(rng.integers(5))
    if form == 0:
        return f"all the {c}{_cup_noun(rng, True)}"
    if form == 1:
        return f"all {c}{_cup_noun(rng, True)}"
    if form == 2:
        return f"{_choice(rng, ('every', 'each'))} {c}{_cup_noun(rng, False)}"
    if form == 3:
        return f"the {c}{_cup_noun(rng, True)}"
    return f"{c}{_cup_noun(rng, True)}" if color else f"all the {_cup_noun(rng, True)}"


def _counted_np(color: str | None, n: int, available: int, rng) -> str:
    """n cups of a colour: "two blue cups", "a red mug", "the red cup" (when it is the only one)."""
    c = f"{color} " if color else ""
    if n == 1:
        options = [f"one {c}{_cup_noun(rng, False)}", f"a {c}{_cup_noun(rng, False)}", f"1 {c}{_cup_noun(rng, False)}"]
        if available == 1:
            options.append(f"the {c}{_cup_noun(rng, False)}")
        return _choice(rng, options)
    return f"{_number(n, rng)} {c}{_cup_noun(rng, True)}"


def _frame(text: str, rng) -> str:
    form = int(rng.integers(3))
    if form in (0, 2):
        text = f"{_choice(rng, _PREFIXES)} {text}"
    if form in (1, 2):
        text += _choice(rng, _SUFFIXES)
    return text


def _finish(text: str, rng) -> str:
    """Sometimes a capital, sometimes a full stop or a question mark after a question."""
    if rng.random() < 0.3:
        text = text[0].upper() + text[1:]
    if text.split()[0].lower() in ("can", "could", "would", "will") and rng.random() < 0.6:
        return text + "?"
    if rng.random() < 0.3:
        text += "."
    return text


# -- constructions -------------------------------------------------------------------------


@dataclass
class _Scene:
    """What the words can refer to: cup colours with their counts, bin colours."""

    spec: SceneSpec

    @property
    def cup_counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for i in self.spec.graspables:
            out[self.spec.objects[i].color] = out.get(self.spec.objects[i].color, 0) + 1
        return dict(sorted(out.items()))

    @property
    def bin_colors(self) -> list[str]:
        return [self.spec.objects[i].color for i in self.spec.bins]

    def bin_word(self, rng) -> str | None:
        """A bin colour for the words, or None ("the bin") when there is one bin."""
        colors = self.bin_colors
        if len(colors) == 1 and rng.random() < 0.3:
            return None
        return _choice(rng, colors)


def _polite(s: _Scene, rng):
    kind = _choice(rng, ("sorting", "kitting"))
    command = draw_command(s.spec, rng, kind)
    text = G.surface(G.command_wording(command, rng))
    return NaturalCommand(_frame(text, rng), "polite", kind, thesis=command)


def _coordinated(s: _Scene, rng):
    counts = s.cup_counts
    if len(counts) < 2:
        return None
    k = 3 if len(counts) >= 3 and rng.random() < 0.3 else 2
    colors = _distinct(rng, counts, k)
    b = s.bin_word(rng)
    names = ", ".join(colors[:-1]) + f" and {colors[-1]}" if k == 3 and rng.random() < 0.5 else " and ".join(colors)
    if rng.random() < 0.5:  # by property: all of each colour
        head = _choice(rng, ("the ", "all the ", "all ", ""))
        text = f"{_choice(rng, _PUT)} {head}{names} {_cup_noun(rng, True)} {_bin_np(b, rng)}"
        return NaturalCommand(text, "coordinated", "sorting", (Part(tuple(Selection(c) for c in colors), b),))
    ns = [int(rng.integers(1, counts[c] + 1)) for c in colors]
    if all(n == 1 for n in ns) and rng.random() < 0.5:
        det = _choice(rng, ("a", "one", "the")) if all(counts[c] == 1 for c in colors) else _choice(rng, ("a", "one"))
        words = f" and {det} ".join(colors)
        text = f"{_choice(rng, _PUT)} {det} {words} {_cup_noun(rng, False)} {_bin_np(b, rng)}"
    else:
        words = " and ".join(f"{_number(n, rng)} {c}" for n, c in zip(ns, colors, strict=True))
        text = f"{_choice(rng, _PUT)} {words} {_cup_noun(rng, ns[-1] > 1)} {_bin_np(b, rng)}"
    sels = tuple(Selection(c, n) for c, n in zip(colors, ns, strict=True))
    return NaturalCommand(text, "coordinated", "kitting", (Part(sels, b),))


def _destinations(s: _Scene, rng):
    counts, bins = s.cup_counts, s.bin_colors
    if len(bins) < 2 or len(counts) < 2:
        return None
    k = 3 if len(bins) >= 3 and len(counts) >= 3 and rng.random() < 0.3 else 2
    colors = _distinct(rng, counts, k)
    targets = _distinct(rng, bins, k)
    parts, phrases, counted = [], [], False
    for c, b in zip(colors, targets, strict=True):
        if rng.random() < 0.5:
            n = int(rng.integers(1, counts[c] + 1))
            phrases.append((_counted_np(c, n, counts[c], rng), b))
            parts.append(Part((Selection(c, n),), b))
            counted = True
        else:
            phrases.append((_all_np(c, rng), b))
            parts.append(Part((Selection(c),), b))
    verb = _choice(rng, _PUT)
    text = f"{verb} {phrases[0][0]} {_bin_np(phrases[0][1], rng)}"
    for np_, b in phrases[1:]:
        joiner = _choice(rng, (" and ", ", then ", " and then ", ", ", " then ", ", and "))
        again = _choice(rng, ("", "", f"{verb} ", f"{_choice(rng, _PUT)} "))
        text += f"{joiner}{again}{np_} {_bin_np(b, rng)}"
    return NaturalCommand(text, "destinations", "kitting" if counted else "sorting", tuple(parts))


_BY_COLOUR = (
    "sort {cups} by {colour}",
    "sort {cups} into the bins by {colour}",
    "sort {cups} into the bins",
    "{put} {each} into the bin that matches its {colour}",
    "{put} {each} in the bin of its {colour}",
    "{put} {each} in the bin with the same {colour}",
    "{put} {cups} in the bins of the same {colour}",
    "{put} {each} in the matching bin",
    "{put} {cups} into the matching bins",
    "{put} {each} into its matching bin",
    "{put} {each} in the same {colour} bin",
    "{put} {cups} into the corresponding bins",
)


def _by_colour(s: _Scene, rng):
    if not set(s.cup_counts) & set(s.bin_colors):
        return None
    template = _choice(rng, _BY_COLOUR)
    cups = _choice(rng, ("the cups", "all the cups", "them", "the mugs", "every cup", "all cups"))
    if "sort" not in template and cups == "them":
        cups = "the cups"
    each = _choice(rng, ("every cup", "each cup", "each mug", "all the cups"))
    text = template.format(cups=cups, each=each, put=_choice(rng, _PUT), colour=_choice(rng, ("colour", "color")))
    return NaturalCommand(text, "by_colour", "sorting", (Part((Selection(),), MATCH),))


def _exclusion(s: _Scene, rng):
    counts = s.cup_counts
    if len(counts) < 2:
        return None
    k = 2 if len(counts) >= 3 and rng.random() < 0.3 else 1
    left_out = _distinct(rng, counts, k)
    plural = k > 1 or counts[left_out[0]] > 1
    names = " and ".join(left_out)
    one = "ones" if plural else "one"
    noun = _cup_noun(rng, plural)
    what = _choice(rng, (f"the {names} {one}", f"the {names} {noun}"))
    head, word = _choice(
        rng,
        (
            ("every cup", "except"), ("all the cups", "except"), ("all but", None), ("all cups", "other than"),
            ("everything", "except"), ("all the mugs", "apart from"), ("every cup", "except for"),
            ("all the cups", "excluding"), ("each cup", "but"),
        ),
    )
    group = f"{head} {what}" if word is None else f"{head} {word} {what}"
    b = s.bin_word(rng)
    text = f"{_choice(rng, _PUT)} {group} {_bin_np(b, rng)}"
    return NaturalCommand(text, "exclusion", "sorting", (Part((Selection(None, None, tuple(left_out)),), b),))


def _indefinite(s: _Scene, rng):
    counts = s.cup_counts
    color = _choice(rng, [None, *counts])
    b = s.bin_word(rng)
    c = f"{color} " if color else ""
    noun = _cup_noun(rng, False)
    if rng.random() < 0.5:
        text = f"{_choice(rng, _PUT)} a {c}{noun} {_bin_np(b, rng)}"
    else:
        pick = _choice(rng, ("pick up", "grab", "take", "get"))
        text = f"{pick} a {c}{noun} and {_choice(rng, ('place', 'put', 'drop', 'set'))} it {_bin_np(b, rng)}"
    return NaturalCommand(text, "indefinite", "kitting", (Part((Selection(color, 1),), b),))


def _both(s: _Scene, rng):
    counts = s.cup_counts
    options = [c for c, n in counts.items() if n == 2]
    if sum(counts.values()) == 2:
        options.append(None)
    if not options:
        return None
    color = _choice(rng, options)
    c = f"{color} " if color else ""
    b = s.bin_word(rng)
    head = _choice(rng, ("both", "both the", "both of the"))
    if head == "both of the":
        head = "both the"
    text = f"{_choice(rng, _PUT)} {head} {c}{_cup_noun(rng, True)} {_bin_np(b, rng)}"
    return NaturalCommand(text, "both", "kitting", (Part((Selection(color, 2),), b),))


def _numerals(s: _Scene, rng):
    counts = s.cup_counts
    total = sum(counts.values())
    b = s.bin_word(rng)
    if rng.random() < 0.4:
        n = int(rng.integers(1, total + 1))
        text = f"{_choice(rng, _PUT)} {_number(n, rng)} {_cup_noun(rng, n > 1)} {_bin_np(b, rng)}"
        return NaturalCommand(text, "numerals", "kitting", (Part((Selection(None, n),), b),))
    color = _choice(rng, list(counts))
    n = int(rng.integers(1, counts[color] + 1))
    word = str(n) if rng.random() < 0.6 else NUMBER_WORDS[n]
    text = f"{_choice(rng, _PUT)} {word} {color} {_cup_noun(rng, n > 1)} {_bin_np(b, rng)}"
    return NaturalCommand(text, "numerals", "kitting", (Part((Selection(color, n),), b),))


def _prepositions(s: _Scene, rng):
    counts = s.cup_counts
    color = _choice(rng, list(counts))
    b = s.bin_word(rng)
    preps = ("on", "onto", "inside", "into")
    if rng.random() < 0.5:
        text = f"{_choice(rng, _PUT)} {_all_np(color, rng)} {_bin_np(b, rng, preps)}"
        return NaturalCommand(text, "prepositions", "sorting", (Part((Selection(color),), b),))
    n = int(rng.integers(1, counts[color] + 1))
    text = f"{_choice(rng, _PUT)} {_counted_np(color, n, counts[color], rng)} {_bin_np(b, rng, preps)}"
    return NaturalCommand(text, "prepositions", "kitting", (Part((Selection(color, n),), b),))


def _plural_definite(s: _Scene, rng):
    counts = s.cup_counts
    color = _choice(rng, [None, *counts])
    c = f"{color} " if color else ""
    b = s.bin_word(rng)
    text = f"{_choice(rng, _PUT)} the {c}{_cup_noun(rng, True)} {_bin_np(b, rng)}"
    return NaturalCommand(text, "plural_definite", "sorting", (Part((Selection(color),), b),))


_DRAW = {
    "polite": _polite,
    "coordinated": _coordinated,
    "destinations": _destinations,
    "by_colour": _by_colour,
    "exclusion": _exclusion,
    "indefinite": _indefinite,
    "both": _both,
    "numerals": _numerals,
    "prepositions": _prepositions,
    "plural_definite": _plural_definite,
}


def draw(scene: SceneSpec, rng: np.random.Generator, construction: str) -> NaturalCommand | None:
    """A command of ``construction`` for ``scene``, or None where the scene cannot have one
    (two destinations need two bins, "both" needs exactly two cups of a kind, ...)."""
    if construction not in _DRAW:
        raise ValueError(f"unknown construction {construction!r}; known: {', '.join(CONSTRUCTIONS)}")
    command = _DRAW[construction](_Scene(scene), rng)
    if command is None:
        return None
    return NaturalCommand(_finish(command.text, rng), command.construction, command.kind, command.parts, command.thesis)
