"""The words commands are made of, with their Penn Treebank tags (thesis table 3.1).

The generator draws from these lists and knows each word's tag, which gives the
gold tags that the tagger is fine-tuned and measured on. The parser maps words
back to meanings (object type, colour, count). Words are lower case.
"""

from __future__ import annotations

import functools

from lcil.scene.objects import COLOR_NAMES

# Verbs that start a clause. Whether a clause picks, places or does both comes from
# its shape (an object, "it", a location), not from the verb.
PICK_VERBS = ("pick", "grab", "take", "lift", "grasp", "get", "collect", "fetch")
PUT_VERBS = ("put", "place", "move", "drop", "set", "transfer", "bring", "stack")
PLACE_VERBS = ("place", "put", "drop", "set", "release", "leave", "lower")
VERBS = tuple(dict.fromkeys(PICK_VERBS + PUT_VERBS + PLACE_VERBS + ("sort", "group", "arrange", "organise", "organize")))


def _gerund(verb: str) -> str:
    if verb.endswith("e"):
        return verb[:-1] + "ing"
    if verb in ("put", "set", "drop", "get"):
        return verb + verb[-1] + "ing"
    if verb == "transfer":
        return "transferring"
    return verb + "ing"


# "would you mind putting the cups ...": -ing forms stand for their verb.
VERB_FORMS = {_gerund(v): v for v in VERBS}
PARTICLES = ("up", "down", "over", "away", "back")  # "pick up the cup", "set the mug down in the bin"

# Nouns: singular -> (plural, object type).
NOUNS: dict[str, tuple[str, str]] = {
    "cup": ("cups", "cup"),
    "mug": ("mugs", "cup"),
    "bin": ("bins", "bin"),
    "box": ("boxes", "bin"),
    "basket": ("baskets", "bin"),
    "container": ("containers", "bin"),
    # The shapes axis's graspables (lcil.scene.objects.SHAPES).
    "block": ("blocks", "block"),
    "brick": ("bricks", "block"),
    "cylinder": ("cylinders", "cylinder"),
}
PLURALS = {plural: singular for singular, (plural, _) in NOUNS.items()}
CUP_NOUNS = tuple(n for n, (_, t) in NOUNS.items() if t == "cup")
BIN_NOUNS = tuple(n for n, (_, t) in NOUNS.items() if t == "bin")
TYPE_NOUNS = {t: tuple(n for n, (_, nt) in NOUNS.items() if nt == t) for t in dict.fromkeys(t for _, t in NOUNS.values())}

# Size adjectives -> the size class they name (lcil.scene.objects.SIZES). A size word
# stands before the colour: "the small blue cup", "all the large blocks".
SIZE_WORDS: dict[str, str] = {"small": "small", "little": "small", "large": "large", "big": "large"}
SIZE_SYNONYMS: dict[str, tuple[str, ...]] = {
    size: tuple(w for w, s in SIZE_WORDS.items() if s == size) for size in dict.fromkeys(SIZE_WORDS.values())
}

# Colours the simulator has, and colour words the tagger should still tag JJ although
# no scene contains them (so "the teal cup" fails as unsatisfiable, not as grammar).
SCENE_COLORS = COLOR_NAMES
OTHER_COLORS = ("pink", "brown", "black", "white", "grey", "gray", "cyan", "violet", "magenta", "teal")
COLORS = SCENE_COLORS + OTHER_COLORS

NUMBERS = {"one": 1, "two": 2, "three": 3, "four": 4, "five": 5, "six": 6, "seven": 7, "eight": 8, "nine": 9, "ten": 10}
DIGITS = {str(v): v for v in NUMBERS.values()}
DETERMINERS = ("the", "a", "an", "any", "these", "those", "this")
UNIVERSAL_DETERMINERS = ("every", "each")  # DT + singular noun, meaning "all"
PREDETERMINERS = ("all", "both")
QUANTIFIERS = PREDETERMINERS + UNIVERSAL_DETERMINERS + ("any",)  # "all of the cups", "each of them"
PREPOSITIONS = ("in", "into", "inside", "on", "onto", "from")
TO = ("to",)
CONJUNCTIONS = ("and",)
PRONOUNS = ("it", "them")
# "the blue ones", "the red one": a noun that stands for the noun of its phrase.
ONE_NOUNS = ("one", "ones")
# "everything": all the cups (only cups can be moved).
EVERYTHING = ("everything",)
# What no earlier part of the command took: "the rest", "the others", "the other
# cups", "the remaining cups", "everything else" (picked cups have left the table,
# so these mean all the cups still there).
REST_NOUNS = ("rest", "others")
REST_ADJECTIVES = ("other", "remaining")
ELSE = ("else",)

# Words around a command that carry no instruction ("please put ...", "can you put
# ..., thanks"). The tagger's rules tag them UH (interjection) or, for "can you",
# MD PRP; the grammar lets them stand before, after and between clauses.
FRAME_WORDS = (
    "please", "kindly", "thanks", "thank", "ok", "okay", "now", "hey", "robot", "just",
    "first", "next", "finally", "also", "afterwards", "too",
)
# Longer frames, tagged UH word by word where the whole sequence appears.
FRAME_PHRASES = (
    ("i", "want", "you", "to"), ("i", "would", "like", "you", "to"), ("i", "d", "like", "you", "to"),
    ("i", "need", "you", "to"), ("thanks", "a", "lot"), ("thank", "you", "very", "much"),
    ("thank", "you", "so", "much"), ("thanks", "so", "much"), ("for", "me"), ("as", "well"),
    ("after", "that"), ("if", "you", "can"), ("would", "you", "mind"), ("do", "you", "mind"),
    ("help", "me"), ("if", "there", "is", "one"), ("if", "possible"),
)
DATIVES = ("me",)  # "grab me the blue mug": after a verb, a frame word
MODALS = ("can", "could", "would", "will")
ADDRESSEE = ("you",)

# Exclusion: "every cup except the blue ones", "all but the green cup", "all the cups
# other than the red one", "everything apart from the blue cups".
EXCEPT_WORDS = ("except", "excluding", "besides", "but")
EXCEPT_PAIRS = (("other", "than"), ("apart", "from"), ("except", "for"))

# Sorting by property: "sort the cups by colour", "put every cup into the bin that
# matches its colour", "put each cup in the matching bin", "... in the bin of the
# same colour".
SORT_VERBS = ("sort", "group", "arrange", "organise", "organize")
COLOR_NOUNS = ("colour", "color", "colours", "colors")
MATCHING = ("matching", "corresponding")
MATCH_VERBS = ("matches", "match", "has", "have")  # "the bin that has the same colour"
# "every cup that is not blue", "the cups that aren't red", "the non-red cups".
BE_VERBS = ("is", "are", "isn", "aren")
NEGATIONS = ("not", "t", "non")
RELATIVES = ("that", "which")
POSSESSIVES = ("its", "their")
SAME = ("same",)
PROPERTY_PREPOSITIONS = ("of", "with", "by")

# Spatial words (beyond the thesis): superlatives pick one object by position.
SUPERLATIVES = {
    "leftmost": "leftmost",
    "rightmost": "rightmost",
    "nearest": "nearest",
    "closest": "nearest",
    "farthest": "farthest",
    "furthest": "farthest",
}
POSITION_SUPERLATIVES = tuple(SUPERLATIVES)  # what the tagger's training commands use
# By size class (the shapes axis): "the largest bin", "the smallest cup".
SUPERLATIVES.update({"largest": "largest", "biggest": "largest", "smallest": "smallest"})

# Word -> gold tag for every word the generator emits.
TAGS: dict[str, str] = {}
for _words, _tag in (
    (VERBS, "VB"),
    (PARTICLES, "RP"),
    (tuple(NOUNS), "NN"),
    (tuple(PLURALS), "NNS"),
    (COLORS, "JJ"),
    (tuple(SIZE_WORDS), "JJ"),
    (tuple(NUMBERS) + tuple(DIGITS), "CD"),
    (DETERMINERS + UNIVERSAL_DETERMINERS, "DT"),
    (PREDETERMINERS, "PDT"),
    (PREPOSITIONS, "IN"),
    (TO, "TO"),
    (CONJUNCTIONS, "CC"),
    (PRONOUNS, "PRP"),
    (tuple(SUPERLATIVES), "JJS"),
):
    for _w in _words:
        TAGS.setdefault(_w, _tag)

# Held out of tagger training, to measure how it does on words it never saw in a
# command: colours and nouns that only the test set uses.
HELD_OUT_COLORS = ("teal", "magenta", "brown", "violet")
HELD_OUT_NOUNS: dict[str, tuple[str, str]] = {
    "bowl": ("bowls", "cup"),
    "glass": ("glasses", "cup"),
    "crate": ("crates", "bin"),
    "bucket": ("buckets", "bin"),
}


@functools.cache
def known_words() -> frozenset[str]:
    """Every word a command may contain; anything else is an unknown word (a typo)."""
    pairs = {w for pair in EXCEPT_PAIRS for w in pair}
    return frozenset(
        set(TAGS)
        | set(HELD_OUT_NOUNS)
        | {p for p, _ in HELD_OUT_NOUNS.values()}
        | set(ONE_NOUNS + EVERYTHING + FRAME_WORDS + MODALS + ADDRESSEE + EXCEPT_WORDS)
        | {w for phrase in FRAME_PHRASES for w in phrase}
        | set(REST_NOUNS + REST_ADJECTIVES + ELSE + DATIVES)
        | set(VERB_FORMS)
        | set(BE_VERBS + NEGATIONS)
        | pairs
        | set(SORT_VERBS + COLOR_NOUNS + MATCHING + MATCH_VERBS + RELATIVES + POSSESSIVES + SAME)
        | set(PROPERTY_PREPOSITIONS)
        | {"then", "and"}
    )


# Words a suggestion may name: the ones a command can use (not the held-out nouns or
# the colours no scene has), grouped by the tag class they stand in.
def _suggestable() -> dict[str, str]:
    words = {w: t for w, t in TAGS.items() if w not in OTHER_COLORS}
    for group, tag in (
        (FRAME_WORDS, "UH"), (EXCEPT_WORDS, "IN"), (COLOR_NOUNS, "NN"), (MATCHING, "JJ"),
        (MATCH_VERBS, "VB"), (ONE_NOUNS, "NN"), (EVERYTHING, "NN"), (MODALS, "MD"),
        (SORT_VERBS, "VB"), (SAME, "JJ"), (PROPERTY_PREPOSITIONS, "IN"), (RELATIVES, "WDT"),
        (POSSESSIVES, "PRP"), (ADDRESSEE, "PRP"), (REST_NOUNS, "NN"), (REST_ADJECTIVES, "JJ"),
    ):
        for w in group:
            words.setdefault(w, tag)
    return words


SUGGESTABLE = _suggestable()
_OPEN_CLASSES = ("NN", "JJ", "VB")


def _edit_distance(a: str, b: str) -> int:
    """Optimal string alignment distance: insertions, deletions, substitutions, swaps."""
    d = [[0] * (len(b) + 1) for _ in range(len(a) + 1)]
    for i in range(len(a) + 1):
        d[i][0] = i
    for j in range(len(b) + 1):
        d[0][j] = j
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            cost = a[i - 1] != b[j - 1]
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                d[i][j] = min(d[i][j], d[i - 2][j - 2] + 1)
    return d[len(a)][len(b)]


def _coarse(tag: str) -> str:
    return tag[:2] if tag[:2] in _OPEN_CLASSES else tag


def closest_word(word: str, tag: str) -> str | None:
    """The known word an unknown one most likely misspells, or None.

    Within one edit (two for words of six letters or more); among those, a word of
    the class the tagger put the unknown word in first ("the bleu cup": an
    adjective, so "blue"), then any closed-class word ("teh" -> "the"); an open-class
    word of another class is not suggested ("the red plate" is not "place").
    """
    limit = 1 if len(word) < 6 else 2
    scored = [(_edit_distance(word, w), w, t) for w, t in SUGGESTABLE.items()]
    near = [(d, w, t) for d, w, t in scored if d <= limit]
    # Ties: a word with the same letters first ("teh": "the" before "ten").
    def rank(d: int, w: str) -> tuple:
        return (d, sorted(w) != sorted(word), w)

    same = sorted(rank(d, w) for d, w, t in near if _coarse(t) == _coarse(tag))
    if same:
        return same[0][2]
    closed = sorted(rank(d, w) for d, w, t in near if _coarse(t) not in _OPEN_CLASSES)
    return closed[0][2] if closed else None


def word_hint(tag: str) -> str:
    """What the unknown word's place in the command could hold, for the error."""
    kind = _coarse(tag)
    if kind == "NN":
        return f"; objects are: {', '.join(NOUNS)}"
    if kind == "JJ":
        return f"; colours are: {', '.join(SCENE_COLORS)}"
    if kind == "VB":
        return f"; verbs are: {', '.join(VERBS)}"
    return ""
